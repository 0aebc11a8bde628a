//! A bounding-volume hierarchy over triangles for the CPU ray tracers
//! (lightmap and ambient-occlusion bakes, reference shadows): binary, split
//! at the median centroid along the widest axis, at most [`LEAF`] triangles
//! per leaf, traversed iteratively near child first.

use glam::Vec3;

/// Largest number of triangles in a leaf.
pub const LEAF: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first triangle; inner: index of the second child (the first follows the node).
    start: u32,
    /// Leaf: triangle count (> 0); inner: 0.
    count: u32,
}

/// The corners of every whole triangle of `m`.
pub fn mesh_triangles(m: &mobivis_data::Mesh) -> impl Iterator<Item = [Vec3; 3]> + '_ {
    m.indices.chunks_exact(3).map(|t| [0, 1, 2].map(|k| m.positions[t[k] as usize]))
}

/// Triangles in a hierarchy of boxes.
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle corners, reordered by the build.
    tris: Vec<[Vec3; 3]>,
}

/// A ray hit: distance along the (unit) direction and the triangle's index in build order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance.
    pub t: f32,
    /// The triangle (in the hierarchy's order).
    pub triangle: usize,
}

impl Bvh {
    /// Builds the hierarchy of `triangles` (degenerate ones included: they are never hit).
    pub fn new(triangles: Vec<[Vec3; 3]>) -> Self {
        let mut tris = triangles;
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF + 1);
        if !tris.is_empty() {
            let n = tris.len();
            build(&mut nodes, &mut tris, 0, n);
        }
        Bvh { nodes, tris }
    }

    /// Triangle count.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Triangle `i` in the hierarchy's order (as [`Hit::triangle`] names it).
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        self.tris[i]
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Whether anything is hit along `dir` (unit) from `origin` closer than `t_max`.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        self.trace(origin, dir, t_max, true).is_some()
    }

    /// The nearest hit along `dir` (unit) from `origin` closer than `t_max`.
    pub fn nearest(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        self.trace(origin, dir, t_max, false)
    }

    fn trace(&self, origin: Vec3, dir: Vec3, t_max: f32, any: bool) -> Option<Hit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = Vec3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut best: Option<Hit> = None;
        let mut limit = t_max;
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = self.nodes[stack[sp] as usize];
            if slab(node.min, node.max, origin, inv, limit).is_none() {
                continue;
            }
            if node.count > 0 {
                for i in node.start as usize..(node.start + node.count) as usize {
                    if let Some(t) = intersect(&self.tris[i], origin, dir)
                        && t < limit
                    {
                        best = Some(Hit { t, triangle: i });
                        if any {
                            return best;
                        }
                        limit = t;
                    }
                }
            } else {
                let (a, b) = (stack[sp] + 1, node.start);
                let da = slab(self.nodes[a as usize].min, self.nodes[a as usize].max, origin, inv, limit);
                let db = slab(self.nodes[b as usize].min, self.nodes[b as usize].max, origin, inv, limit);
                // Push the far child first so the near one is visited next.
                let order = match (da, db) {
                    (Some(x), Some(y)) if y < x => [Some(a), Some(b)],
                    (Some(_), Some(_)) => [Some(b), Some(a)],
                    (Some(_), None) => [None, Some(a)],
                    (None, Some(_)) => [None, Some(b)],
                    (None, None) => [None, None],
                };
                for c in order.into_iter().flatten() {
                    if sp < stack.len() {
                        stack[sp] = c;
                        sp += 1;
                    }
                }
            }
        }
        best
    }
}

fn build(nodes: &mut Vec<Node>, tris: &mut [[Vec3; 3]], offset: usize, n: usize) -> usize {
    let slice = &mut tris[offset..offset + n];
    let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let (mut cmin, mut cmax) = (min, max);
    for t in slice.iter() {
        for v in t {
            min = min.min(*v);
            max = max.max(*v);
        }
        let c = (t[0] + t[1] + t[2]) / 3.0;
        cmin = cmin.min(c);
        cmax = cmax.max(c);
    }
    let index = nodes.len();
    nodes.push(Node { min, max, start: offset as u32, count: n as u32 });
    // The recursion depth is ≤ log2(n / LEAF) + 1 ≤ 32: medians halve the range.
    if n <= LEAF {
        return index;
    }
    let extent = cmax - cmin;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mid = n / 2;
    slice.select_nth_unstable_by(mid, |a, b| {
        let ca = a[0][axis] + a[1][axis] + a[2][axis];
        let cb = b[0][axis] + b[1][axis] + b[2][axis];
        ca.total_cmp(&cb)
    });
    build(nodes, tris, offset, mid);
    let second = build(nodes, tris, offset + mid, n - mid);
    nodes[index].start = second as u32;
    nodes[index].count = 0;
    index
}

/// Entry distance of the ray into the box, if it enters before `t_max`.
fn slab(min: Vec3, max: Vec3, o: Vec3, inv: Vec3, t_max: f32) -> Option<f32> {
    let t0 = (min - o) * inv;
    let t1 = (max - o) * inv;
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element().min(t_max);
    (near <= far).then_some(near)
}

/// Möller–Trumbore, two-sided; hits at t > 0.
fn intersect(t: &[Vec3; 3], o: Vec3, d: Vec3) -> Option<f32> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let dist = e2.dot(q) * inv;
    (dist > 0.0).then_some(dist)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A brute-force nearest hit over every triangle.
    fn brute(tris: &[[Vec3; 3]], o: Vec3, d: Vec3) -> Option<f32> {
        tris.iter().filter_map(|t| intersect(t, o, d)).fold(None, |a: Option<f32>, t| Some(a.map_or(t, |a| a.min(t))))
    }

    #[test]
    fn hierarchy_agrees_with_brute_force() {
        // A sphere of 2,000 triangles plus a floor; rays from many origins.
        let mut tris = Vec::new();
        let sphere = mobivis_data::synthetic::uv_sphere(Vec3::new(0.0, 1.0, 0.0), 1.0, 20);
        for t in sphere.indices.chunks(3) {
            tris.push([0, 1, 2].map(|k| sphere.positions[t[k] as usize]));
        }
        tris.push([Vec3::new(-5.0, 0.0, -5.0), Vec3::new(5.0, 0.0, 5.0), Vec3::new(5.0, 0.0, -5.0)]);
        let bvh = Bvh::new(tris.clone());
        assert_eq!(bvh.len(), tris.len());
        let mut rng = 12345u32;
        let mut next = || {
            rng = rng.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (rng >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        let mut hits = 0;
        for _ in 0..2000 {
            let o = Vec3::new(next() * 3.0, next() * 2.0 + 1.0, next() * 3.0);
            let d = Vec3::new(next(), next(), next()).normalize();
            let want = brute(&tris, o, d);
            let got = bvh.nearest(o, d, f32::INFINITY).map(|h| h.t);
            match (want, got) {
                (Some(a), Some(b)) => assert!((a - b).abs() < 1e-4, "{o} {d}: {a} vs {b}"),
                (None, None) => {}
                _ => panic!("{o} {d}: brute {want:?} vs bvh {got:?}"),
            }
            assert_eq!(bvh.occluded(o, d, 1e9), want.is_some());
            hits += want.is_some() as usize;
        }
        assert!(hits > 500, "the test rays must hit often ({hits})");
    }
}
