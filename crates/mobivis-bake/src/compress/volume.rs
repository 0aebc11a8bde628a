//! Block compression of 8-bit volume slices ([`SliceCodec`]) for the
//! formats of [`VolumeCodec`]:
//!
//! - BC4, BC1, ETC2 RGB and EAC R11 are encoded with etcpak (`ctt-etcpak`);
//!   BC4, BC1 and EAC R11 are decoded by our own decoders, written from the
//!   format specifications (Khronos Data Format 1.3, §19–21) and checked
//!   against etcpak's in the tests; ETC2 RGB is decoded by etcpak.
//! - ASTC 4×4, 6×6 and 8×8 (LDR, luminance `rrr1`) are encoded and decoded
//!   by ARM's astcenc (`ctt-astcenc`, medium preset), one context per worker.
//!
//! Single-channel formats carry the value in R; BC1 and ETC2 carry it in
//! R, G and B, and decode to their mean (the ray caster averages them too).

use mobivis_data::gpu_volume::{SliceCodec, VolumeCodec};
use rayon::prelude::*;

/// The codec of a format.
pub fn slice_codec(codec: VolumeCodec) -> Box<dyn SliceCodec> {
    match codec {
        VolumeCodec::Astc4x4 | VolumeCodec::Astc6x6 | VolumeCodec::Astc8x8 => Box::new(Astc(codec)),
        _ => Box::new(Etcpak(codec)),
    }
}

/// Expands 8-bit values to 4-byte pixels, the value in R, G and B (for
/// etcpak's BC codecs RGBA, for its ETC codecs BGRA: the same bytes).
fn gray_pixels(t: &[u8]) -> Vec<u8> {
    t.iter().flat_map(|&v| [v, v, v, 255]).collect()
}

fn check_len(blocks: &[u8], codec: VolumeCodec, w: u32, h: u32) -> Result<(), String> {
    let want = codec.slice_bytes(w, h) as usize;
    if blocks.len() != want || !w.is_multiple_of(codec.block()) || !h.is_multiple_of(codec.block()) {
        return Err(format!("{codec}: a {w}×{h} slice has {want} bytes of blocks, got {}", blocks.len()));
    }
    Ok(())
}

/// Visits the 4×4 blocks of a `w × h` slice: `f(block bytes, texels)`
/// fills the 16 texels (row-major) the block decodes to.
fn decode_4x4(blocks: &[u8], w: u32, h: u32, f: impl Fn(&[u8], &mut [f32; 16])) -> Vec<f32> {
    let (bw, bh) = (w as usize / 4, h as usize / 4);
    let mut out = vec![0.0; w as usize * h as usize];
    let mut t = [0.0f32; 16];
    for by in 0..bh {
        for bx in 0..bw {
            let b = &blocks[(by * bw + bx) * 8..][..8];
            f(b, &mut t);
            for y in 0..4 {
                for x in 0..4 {
                    out[(by * 4 + y) * w as usize + bx * 4 + x] = t[y * 4 + x];
                }
            }
        }
    }
    out
}

/// BC4 unsigned: two 8-bit endpoints and 3-bit indices, texel 0 in the
/// lowest bits.
pub fn decode_bc4_block(b: &[u8], t: &mut [f32; 16]) {
    let (r0, r1) = (b[0] as f32, b[1] as f32);
    let mut pal = [0.0f32; 8];
    pal[0] = r0;
    pal[1] = r1;
    if b[0] > b[1] {
        for i in 1..7 {
            pal[i + 1] = ((7 - i) as f32 * r0 + i as f32 * r1) / 7.0;
        }
    } else {
        for i in 1..5 {
            pal[i + 1] = ((5 - i) as f32 * r0 + i as f32 * r1) / 5.0;
        }
        pal[6] = 0.0;
        pal[7] = 255.0;
    }
    let bits = u64::from_le_bytes([b[2], b[3], b[4], b[5], b[6], b[7], 0, 0]);
    for (i, v) in t.iter_mut().enumerate() {
        *v = pal[((bits >> (3 * i)) & 7) as usize] / 255.0;
    }
}

/// BC1: two RGB 5:6:5 endpoints and 2-bit indices; the mean of R, G and B
/// (the fourth colour of the three-colour mode is black).
pub fn decode_bc1_block(b: &[u8], t: &mut [f32; 16]) {
    let c = [u16::from_le_bytes([b[0], b[1]]), u16::from_le_bytes([b[2], b[3]])];
    let rgb = |c: u16| {
        let (r, g, bl) = ((c >> 11) as f32 / 31.0, ((c >> 5) & 63) as f32 / 63.0, (c & 31) as f32 / 31.0);
        (r + g + bl) / 3.0
    };
    let (e0, e1) = (rgb(c[0]), rgb(c[1]));
    let pal = if c[0] > c[1] {
        [e0, e1, (2.0 * e0 + e1) / 3.0, (e0 + 2.0 * e1) / 3.0]
    } else {
        [e0, e1, (e0 + e1) / 2.0, 0.0]
    };
    let bits = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
    for (i, v) in t.iter_mut().enumerate() {
        *v = pal[((bits >> (2 * i)) & 3) as usize];
    }
}

/// The EAC / ETC2 alpha modifier tables.
const EAC_MODIFIERS: [[i32; 8]; 16] = [
    [-3, -6, -9, -15, 2, 5, 8, 14],
    [-3, -7, -10, -13, 2, 6, 9, 12],
    [-2, -5, -8, -13, 1, 4, 7, 12],
    [-2, -4, -6, -13, 1, 3, 5, 12],
    [-3, -6, -8, -12, 2, 5, 7, 11],
    [-3, -7, -9, -11, 2, 6, 8, 10],
    [-4, -7, -8, -11, 3, 6, 7, 10],
    [-3, -5, -8, -11, 2, 4, 7, 10],
    [-2, -6, -8, -10, 1, 5, 7, 9],
    [-2, -5, -8, -10, 1, 4, 7, 9],
    [-2, -4, -8, -10, 1, 3, 7, 9],
    [-2, -5, -7, -10, 1, 4, 6, 9],
    [-3, -4, -7, -10, 2, 3, 6, 9],
    [-1, -2, -3, -10, 0, 1, 2, 9],
    [-4, -6, -8, -9, 3, 5, 7, 8],
    [-3, -5, -7, -9, 2, 4, 6, 8],
];

/// EAC R11 unsigned: a big-endian 64-bit word of base (8 bits), multiplier
/// (4), table (4) and sixteen 3-bit indices, texels in column-major order;
/// values of 11 bits.
pub fn decode_eac_r11_block(b: &[u8], t: &mut [f32; 16]) {
    let word = u64::from_be_bytes(b[..8].try_into().expect("8 bytes"));
    let base = (word >> 56) as i32;
    let mult = ((word >> 52) & 15) as i32;
    let table = &EAC_MODIFIERS[((word >> 48) & 15) as usize];
    for i in 0..16 {
        let m = table[((word >> (45 - 3 * i)) & 7) as usize];
        let v = if mult != 0 { base * 8 + 4 + m * mult * 8 } else { base * 8 + 4 + m };
        let (x, y) = (i / 4, i % 4);
        t[y * 4 + x] = v.clamp(0, 2047) as f32 / 2047.0;
    }
}

/// etcpak's encoders (and its ETC2 RGB decoder).
struct Etcpak(VolumeCodec);

impl SliceCodec for Etcpak {
    fn codec(&self) -> VolumeCodec {
        self.0
    }

    fn encode(&self, texels: &[u8], w: u32, h: u32) -> Vec<u8> {
        use ctt_etcpak as e;
        let px = gray_pixels(texels);
        let s = e::Surface::new(&px, w, h);
        match self.0 {
            VolumeCodec::Bc4 => e::bc4::compress_blocks(&s),
            VolumeCodec::Bc1 => e::bc1::compress_blocks(&s),
            VolumeCodec::Etc2 => e::etc2_rgb::compress_blocks(&s, false),
            VolumeCodec::Eac => e::eac_r::compress_blocks(&s),
            c => unreachable!("{c} is not an etcpak format"),
        }
    }

    fn encode_all(&self, slices: &[Vec<u8>], w: u32, h: u32) -> Vec<Vec<u8>> {
        slices.par_iter().map(|s| self.encode(s, w, h)).collect()
    }

    fn decode(&self, blocks: &[u8], w: u32, h: u32) -> Result<Vec<f32>, String> {
        check_len(blocks, self.0, w, h)?;
        Ok(match self.0 {
            VolumeCodec::Bc4 => decode_4x4(blocks, w, h, decode_bc4_block),
            VolumeCodec::Bc1 => decode_4x4(blocks, w, h, decode_bc1_block),
            VolumeCodec::Eac => decode_4x4(blocks, w, h, decode_eac_r11_block),
            _ => ctt_etcpak::decode::decode_rgb(blocks, w, h)
                .chunks_exact(4)
                .map(|p| (p[0] as f32 + p[1] as f32 + p[2] as f32) / (3.0 * 255.0))
                .collect(),
        })
    }
}

/// ARM's astcenc, LDR, luminance.
struct Astc(VolumeCodec);

impl Astc {
    fn context(&self) -> Result<ctt_astcenc::Context, String> {
        use ctt_astcenc as a;
        let b = self.0.block();
        let config = a::config_init(a::Profile::Ldr, b, b, 1, a::Preset::Medium, a::Flags::empty())
            .map_err(|e| format!("astcenc: {e:?}"))?;
        a::Context::new(&config).map_err(|e| format!("astcenc: {e:?}"))
    }

    fn image(
        dims: (u32, u32),
        data_type: ctt_astcenc::bindings::astcenc_type,
        plane: &mut *mut std::ffi::c_void,
    ) -> ctt_astcenc::bindings::astcenc_image {
        ctt_astcenc::bindings::astcenc_image { dim_x: dims.0, dim_y: dims.1, dim_z: 1, data_type, data: plane }
    }

    fn encode_with(&self, ctx: &mut ctt_astcenc::Context, texels: &[u8], w: u32, h: u32) -> Vec<u8> {
        let mut px = gray_pixels(texels);
        let mut plane = px.as_mut_ptr().cast::<std::ffi::c_void>();
        let mut img = Self::image((w, h), ctt_astcenc::bindings::astcenc_type_ASTCENC_TYPE_U8, &mut plane);
        let mut out = vec![0u8; self.0.slice_bytes(w, h) as usize];
        ctx.compress(&mut img, ctt_astcenc::Swizzle::RRR1, &mut out).expect("astcenc accepts a whole-block LDR slice");
        ctx.compress_reset().expect("astcenc reset");
        out
    }
}

impl SliceCodec for Astc {
    fn codec(&self) -> VolumeCodec {
        self.0
    }

    fn encode(&self, texels: &[u8], w: u32, h: u32) -> Vec<u8> {
        let mut ctx = self.context().expect("astcenc opens a context for its own block sizes");
        self.encode_with(&mut ctx, texels, w, h)
    }

    fn encode_all(&self, slices: &[Vec<u8>], w: u32, h: u32) -> Vec<Vec<u8>> {
        // One context per worker (allocating one costs more than a small slice).
        let per = slices.len().div_ceil(rayon::current_num_threads().max(1)).max(1);
        slices
            .par_chunks(per)
            .flat_map_iter(|chunk| {
                let mut ctx = self.context().expect("astcenc opens a context for its own block sizes");
                chunk.iter().map(|s| self.encode_with(&mut ctx, s, w, h)).collect::<Vec<_>>()
            })
            .collect()
    }

    fn decode(&self, blocks: &[u8], w: u32, h: u32) -> Result<Vec<f32>, String> {
        check_len(blocks, self.0, w, h)?;
        let mut ctx = self.context()?;
        let mut px = vec![0f32; w as usize * h as usize * 4];
        let mut plane = px.as_mut_ptr().cast::<std::ffi::c_void>();
        let mut img = Self::image((w, h), ctt_astcenc::bindings::astcenc_type_ASTCENC_TYPE_F32, &mut plane);
        ctx.decompress(blocks, &mut img, ctt_astcenc::Swizzle::IDENTITY).map_err(|e| format!("astcenc: {e:?}"))?;
        Ok(px.chunks_exact(4).map(|p| p[0]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slice with smooth ramps, edges and flat areas.
    fn slice(w: u32, h: u32) -> Vec<u8> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                let v = if (x - 20.0).hypot(y - 14.0) < 9.0 { 230.0 } else { 40.0 + 2.5 * x + 30.0 * (y * 0.3).sin() };
                v.clamp(0.0, 255.0) as u8
            })
            .collect()
    }

    fn psnr(a: &[f32], b: &[u8]) -> f64 {
        let mse = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64 / 255.0).powi(2)).sum::<f64>() / a.len() as f64;
        10.0 * (1.0 / mse.max(1e-12)).log10()
    }

    #[test]
    fn every_codec_round_trips_a_slice_within_its_quality() {
        let (w, h) = (48, 48);
        let s = slice(w, h);
        for c in VolumeCodec::ALL {
            let codec = slice_codec(c);
            let blocks = codec.encode(&s, w, h);
            assert_eq!(blocks.len() as u64, c.slice_bytes(w, h), "{c}");
            let back = codec.decode(&blocks, w, h).unwrap();
            let db = psnr(&back, &s);
            // BC1's 5:6:5 grey and ASTC 8×8 at 2 bits per texel are the coarsest.
            let floor = match c {
                VolumeCodec::Astc8x8 | VolumeCodec::Bc1 => 30.0,
                _ => 36.0,
            };
            assert!(db > floor, "{c}: {db:.1} dB");
            assert!(codec.decode(&blocks[1..], w, h).is_err());
        }
    }

    #[test]
    fn our_decoders_match_etcpaks() {
        let (w, h) = (32, 32);
        let s = slice(w, h);
        let px = gray_pixels(&s);
        let surf = ctt_etcpak::Surface::new(&px, w, h);
        let cases = [
            (VolumeCodec::Bc4, ctt_etcpak::bc4::compress_blocks(&surf)),
            (VolumeCodec::Bc1, ctt_etcpak::bc1::compress_blocks(&surf)),
            (VolumeCodec::Eac, ctt_etcpak::eac_r::compress_blocks(&surf)),
        ];
        for (c, blocks) in cases {
            let ours = slice_codec(c).decode(&blocks, w, h).unwrap();
            let theirs: Vec<f32> = match c {
                VolumeCodec::Bc4 => {
                    ctt_etcpak::decode::decode_bc4(&blocks, w, h).chunks(4).map(|p| p[0] as f32).collect()
                }
                VolumeCodec::Bc1 => ctt_etcpak::decode::decode_bc1(&blocks, w, h)
                    .chunks(4)
                    .map(|p| (p[0] as f32 + p[1] as f32 + p[2] as f32) / 3.0)
                    .collect(),
                // etcpak's R11 decoder writes the 11-bit value / 8 in the lowest byte.
                _ => ctt_etcpak::decode::decode_r(&blocks, w, h, false)
                    .chunks(4)
                    .map(|p| p[0] as f32 * 255.0 / 255.875)
                    .collect(),
            };
            // etcpak 0.6.1's BC1 decoder writes only the first row of each
            // block (DecodeBc1Part stores four texels): compare those rows.
            let rows = |i: &usize| c != VolumeCodec::Bc1 || (*i / w as usize).is_multiple_of(4);
            let worst =
                (0..ours.len()).filter(rows).map(|i| (ours[i] * 255.0 - theirs[i]).abs()).fold(0.0f32, f32::max);
            // etcpak interpolates 8-bit integers and truncates (up to one
            // level low, plus the 5:6:5 expansion's rounding); we interpolate exactly.
            assert!(worst <= 1.5, "{c}: our decoder differs from etcpak's by {worst:.2} of 255");
        }
    }

    #[test]
    fn bc4_and_eac_decode_hand_made_blocks() {
        let mut t = [0.0; 16];
        // BC4, eight-value mode: endpoints 255 and 0, texel 0 index 0, texel 1 index 2 (6/7).
        decode_bc4_block(&[255, 0, 0b1001_0000, 0, 0, 0, 0, 0], &mut t);
        assert_eq!(t[0], 1.0);
        assert!((t[1] - 6.0 / 7.0).abs() < 1e-6, "{}", t[1]);
        // Six-value mode: index 6 is 0, 7 is 1.
        decode_bc4_block(&[10, 200, 0b0011_1110, 0, 0, 0, 0, 0], &mut t);
        assert_eq!((t[0], t[1]), (0.0, 1.0));
        // EAC: base 128, multiplier 1, table 13, every index 4 (modifier 0): 128·8 + 4.
        let word: u64 = (128u64 << 56) | (1 << 52) | (13 << 48) | (0..16).fold(0u64, |w, i| w | (4 << (45 - 3 * i)));
        decode_eac_r11_block(&word.to_be_bytes(), &mut t);
        assert!(t.iter().all(|&v| (v - 1028.0 / 2047.0).abs() < 1e-6));
    }
}
