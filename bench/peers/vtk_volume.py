#!/usr/bin/env python3
"""Peer benchmark: VTK's vtkGPUVolumeRayCastMapper on the same volume, transfer
function, image size, sample distance, camera path and shading as
`mobivis bench volume`, timed frame by frame, written in the bench JSON shape.

How it renders without a display
--------------------------------
The PyPI `vtk` wheel (verified: vtk==9.7.2, Python 3.11, Debian 12, Mesa 22.3.6)
picks the OpenGL window class at run time. This script sets
``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` before importing VTK (unless
the variable is already set), so `vtkRenderWindow()` becomes a
`vtkEGLRenderWindow`: a headless EGL context (Mesa's llvmpipe when there is no
GPU, "OpenGL renderer string: llvmpipe (LLVM 15.0.6, 256 bits)", OpenGL 4.5
core), with `SetOffScreenRendering(1)`. No X server, Xvfb or OSMesa is needed.
  - Without the variable the wheel first tries X (vtkXOpenGLRenderWindow),
    warns "bad X server connection. DISPLAY=" and then falls back to EGL
    itself; setting the variable skips the warning.
  - `VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow` (OSMesa) fails here:
    "libOSMesa not found" (Debian's libosmesa6 is not installed); EGL is used.
  - Debian packages needed: libegl1 libegl-mesa0 libgl1-mesa-dri (and libgl1).

Timing: `--warmup` untimed frames at the start pose (shader compile, texture
upload), then `--frames` frames, each timed as `Render()` + `WaitForCompletion()`
(glFinish), with `camera.Azimuth(1)` after each timed frame, so timed frame k
is at azimuth k degrees (0 = anterior view, 90 = patient's left).

Samples per frame: the mean over the timed frames of sum over pixel rays of
floor(length of the ray inside the volume box / step + 0.5), as mobivis counts
them (an upper bound: early ray termination is ignored by both).
"""

import argparse
import gzip
import json
import math
import os
import re
import sys
import time

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402

from vtkmodules.vtkCommonCore import VTK_SHORT, vtkVersion  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPiecewiseFunction  # noqa: E402
from vtkmodules.util import numpy_support  # noqa: E402
from vtkmodules.vtkIOImage import vtkPNGReader, vtkPNGWriter  # noqa: E402
from vtkmodules.vtkRenderingCore import (  # noqa: E402
    vtkColorTransferFunction,
    vtkRenderer,
    vtkRenderWindow,
    vtkVolume,
    vtkVolumeProperty,
    vtkWindowToImageFilter,
)
import vtkmodules.vtkRenderingOpenGL2  # noqa: E402,F401  (registers the OpenGL factories)
from vtkmodules.vtkRenderingVolumeOpenGL2 import vtkOpenGLGPUVolumeRayCastMapper  # noqa: E402,F401
from vtkmodules.vtkRenderingVolume import vtkGPUVolumeRayCastMapper  # noqa: E402

FOVY_DEG = 30.0

NRRD_TYPES = {
    "signed char": "i1", "int8": "i1", "int8_t": "i1",
    "uchar": "u1", "unsigned char": "u1", "uint8": "u1", "uint8_t": "u1",
    "short": "i2", "short int": "i2", "signed short": "i2", "signed short int": "i2", "int16": "i2", "int16_t": "i2",
    "ushort": "u2", "unsigned short": "u2", "unsigned short int": "u2", "uint16": "u2", "uint16_t": "u2",
    "int": "i4", "signed int": "i4", "int32": "i4", "int32_t": "i4",
    "uint": "u4", "unsigned int": "u4", "uint32": "u4", "uint32_t": "u4",
    "float": "f4", "double": "f8",
}


def read_nrrd(path):
    """3-D NRRD (detached .nhdr + data file, or attached .nrrd), raw or gzip.
    Returns (array indexed [z, y, x], spacing (sx, sy, sz))."""
    blob = open(path, "rb").read()
    if not blob.startswith(b"NRRD000"):
        sys.exit(f"{path}: not a NRRD file")
    end = blob.find(b"\n\n")
    head = blob[: end if end >= 0 else len(blob)].decode("latin-1")
    fields = {}
    for line in head.splitlines()[1:]:
        if line.startswith("#") or ":=" in line or ":" not in line:
            continue
        k, v = line.split(":", 1)
        fields[k.strip().lower()] = v.strip()
    sizes = [int(s) for s in fields["sizes"].split()]
    if len(sizes) != 3:
        sys.exit(f"{path}: only 3-D volumes are supported (sizes {sizes})")
    dtype = np.dtype(NRRD_TYPES[" ".join(fields["type"].split())])
    if dtype.itemsize > 1:
        dtype = dtype.newbyteorder("<" if fields.get("endian", "little") == "little" else ">")
    if "space directions" in fields:
        vecs = re.findall(r"\(([^)]*)\)", fields["space directions"])
        spacing = [math.sqrt(sum(float(c) ** 2 for c in v.split(","))) for v in vecs]
    elif "spacings" in fields:
        spacing = [float(s) if s.lower() != "nan" else 1.0 for s in fields["spacings"].split()]
    else:
        spacing = [1.0, 1.0, 1.0]
    datafile = fields.get("data file") or fields.get("datafile")
    if datafile:
        raw = open(os.path.join(os.path.dirname(os.path.abspath(path)), datafile), "rb").read()
    else:
        raw = blob[end + 2:]
    enc = fields.get("encoding", "raw").lower()
    if enc in ("gz", "gzip"):
        raw = gzip.decompress(raw)
    elif enc != "raw":
        sys.exit(f"{path}: encoding {enc} not supported (raw or gzip)")
    n = sizes[0] * sizes[1] * sizes[2]
    arr = np.frombuffer(raw, dtype=dtype, count=n).astype(dtype.newbyteorder("="))
    return arr.reshape(sizes[2], sizes[1], sizes[0]), tuple(spacing)


def synthetic(n):
    """An n^3 int16 'head': air -1000, soft tissue 40, a bone shell 1000, a dense core 1500."""
    c = (np.arange(n) + 0.5) / n - 0.5
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt(x * x + y * y + (z * 1.2) ** 2)
    v = np.full((n, n, n), -1000, np.int16)
    v[r < 0.42] = 1000
    v[r < 0.38] = 40
    v[np.sqrt((x - 0.12) ** 2 + y * y + z * z) < 0.08] = 1500
    return v, (1.0, 1.0, 1.0)


def wavelet(n):
    """VTK's own wavelet (vtkRTAnalyticSource, default parameters) over the
    extent -(n/2 - 1) .. n/2 per axis, as TestGPURayCastMapperBenchmark makes it
    (256: -127 .. 128), as a float32 (z, y, x) array with unit spacing."""
    from vtkmodules.vtkImagingCore import vtkRTAnalyticSource

    src = vtkRTAnalyticSource()
    lo = -(n // 2 - 1)
    src.SetWholeExtent(lo, lo + n - 1, lo, lo + n - 1, lo, lo + n - 1)
    src.SetCenter(0.0, 0.0, 0.0)
    src.Update()
    arr = numpy_support.vtk_to_numpy(src.GetOutput().GetPointData().GetScalars())
    return arr.astype(np.float32).reshape(n, n, n), (1.0, 1.0, 1.0)


def read_png_rgb(path):
    """An RGB(A) PNG as a (rows, cols, 3) uint8 array, bottom row first (VTK's order)."""
    r = vtkPNGReader()
    r.SetFileName(path)
    r.Update()
    img = r.GetOutput()
    w, h, _ = img.GetDimensions()
    a = numpy_support.vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)
    return a[:, :, :3]


def psnr(a, b):
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 99.0 if mse == 0.0 else 10.0 * math.log10(255.0 * 255.0 / mse)


def to_image_data(arr, spacing, cell_data=False):
    """vtkImageData centred on the origin (the voxel frame of mobivis, whose box
    is centred at 0). int16 stays VTK_SHORT. Point scalars (the default, what
    VTK's readers give) put the box on the outer voxel centres, (dims - 1) x
    spacing; cell scalars give mobivis' box, dims x spacing."""
    nz, ny, nx = arr.shape
    img = vtkImageData()
    add = 1 if cell_data else 0
    img.SetDimensions(nx + add, ny + add, nz + add)
    img.SetSpacing(*spacing)
    img.SetOrigin(*[-(n - 1 + add) * s / 2.0 for n, s in zip((nx, ny, nz), spacing)])
    flat = np.ascontiguousarray(arr).ravel()  # x fastest, then y, then z
    kw = {"array_type": VTK_SHORT} if flat.dtype == np.int16 else {}
    scalars = numpy_support.numpy_to_vtk(flat, deep=True, **kw)
    scalars.SetName("scalars")
    (img.GetCellData() if cell_data else img.GetPointData()).SetScalars(scalars)
    return img


def volume_property(tf, value_range, min_spacing):
    lo, hi = value_range
    norm = tf.get("units", "value") == "normalized"

    def x_of(x):
        return lo + x * (hi - lo) if norm else x

    color = vtkColorTransferFunction()
    for x, r, g, b in tf["color"]:
        color.AddRGBPoint(x_of(x), r, g, b)
    opacity = vtkPiecewiseFunction()
    for x, a in tf["opacity"]:
        opacity.AddPoint(x_of(x), a)
    prop = vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    # Opacity in our TF is per one voxel of the smallest spacing; VTK's unit
    # distance says the same in world units (mm).
    prop.SetScalarOpacityUnitDistance(min_spacing)
    prop.SetInterpolationTypeToLinear()
    if tf.get("shade", False):
        prop.ShadeOn()
        prop.SetAmbient(0.25)
        prop.SetDiffuse(0.7)
        prop.SetSpecular(0.25)
        prop.SetSpecularPower(24.0)
    else:
        prop.ShadeOff()
    return prop


def fit_distance(radius, aspect):
    """mobivis' camera fit: the bounding sphere fills the narrower view angle, 2% margin."""
    half = math.tan(math.radians(FOVY_DEG) * 0.5)
    half_min = half * aspect if aspect < 1.0 else half
    return radius / math.sin(math.atan(half_min)) * 1.02


def samples_per_frame(camera, bounds, width, height, step):
    """Sum over pixel rays of floor(len inside box / step + 0.5), with mobivis'
    ray through pixel centres."""
    eye = np.array(camera.GetPosition())
    fwd = np.array(camera.GetFocalPoint()) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, np.array(camera.GetViewUp()))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    t = math.tan(math.radians(camera.GetViewAngle()) * 0.5)
    nx = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    ny = 1.0 - (np.arange(height) + 0.5) / height * 2.0
    d = fwd[None, None, :] + right * (t * width / height) * nx[None, :, None] + up * t * ny[:, None, None]
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    lo = np.array(bounds[0::2])
    hi = np.array(bounds[1::2])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        ta = (lo - eye) * inv
        tb = (hi - eye) * inv
    tnear = np.nanmax(np.minimum(ta, tb), axis=2)
    tfar = np.nanmin(np.maximum(ta, tb), axis=2)
    t0 = np.maximum(tnear, 0.0)
    length = np.where(tfar > t0, tfar - t0, 0.0)
    return float(np.floor(length / step + 0.5).sum())


def gl_renderer(render_window):
    for line in render_window.ReportCapabilities().splitlines():
        if line.strip().startswith("OpenGL renderer string:"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def percentile(v, p):
    """Linearly interpolated percentile (numpy's default method)."""
    return float(np.percentile(np.asarray(v), p))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--input", help="NRRD volume (.nhdr + raw/gzip data file, or attached .nrrd)")
    src.add_argument("--synthetic", type=int, metavar="N", help="N^3 synthetic int16 test volume")
    src.add_argument("--wavelet", type=int, metavar="N",
                     help="VTK's N^3 wavelet (vtkRTAnalyticSource), as its GPU ray-cast benchmark uses (256)")
    ap.add_argument("--size", default="512x512", help="WxH image size")
    ap.add_argument("--frames", type=int, default=50, help="timed frames (at least 1)")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--step-mm", type=float, default=None, help="sample distance in mm (default 0.5 x smallest spacing)")
    ap.add_argument("--tf", required=True, help="transfer function JSON (mobivis preset format)")
    ap.add_argument("--mode", choices=("composite", "mip"), default="composite")
    ap.add_argument("--json", required=True, help="output JSON path")
    ap.add_argument("--png", help="write the first timed frame here")
    ap.add_argument("--reference", help="PNG of the first timed frame to score against (psnr_vs_reference), "
                    "e.g. mobivis' CPU reference from `mobivis bench volume --save-reference`")
    ap.add_argument("--cell-data", action="store_true",
                    help="voxels as cell scalars: the box is dims x spacing like mobivis' (default: point scalars)")
    args = ap.parse_args()

    width, height = (int(s) for s in args.size.lower().split("x"))
    if args.frames < 1:
        ap.error("--frames must be at least 1")
    if args.input:
        arr, spacing = read_nrrd(args.input)
        input_name = args.input
    elif args.wavelet:
        arr, spacing = wavelet(args.wavelet)
        input_name = f"vtk-wavelet-{args.wavelet}"
    else:
        arr, spacing = synthetic(args.synthetic)
        input_name = f"synthetic:{args.synthetic}"
    min_sp = min(spacing)
    step = args.step_mm if args.step_mm else 0.5 * min_sp
    with open(args.tf) as f:
        tf = json.load(f)
    value_range = (float(arr.min()), float(arr.max()))
    img = to_image_data(arr, spacing, args.cell_data)

    mapper = vtkGPUVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetLockSampleDistanceToInputSpacing(0)
    mapper.SetSampleDistance(step)
    mapper.SetImageSampleDistance(1.0)
    mapper.SetUseJittering(0)
    if args.mode == "mip":
        mapper.SetBlendModeToMaximumIntensity()
    else:
        mapper.SetBlendModeToComposite()

    volume = vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(volume_property(tf, value_range, min_sp))

    renderer = vtkRenderer()
    renderer.SetBackground(0.0, 0.0, 0.0)
    renderer.AddVolume(volume)  # default light: a headlight, like mobivis
    rw = vtkRenderWindow()
    rw.SetOffScreenRendering(1)
    rw.SetMultiSamples(0)
    rw.SetSize(width, height)
    rw.AddRenderer(renderer)

    # Camera: perspective, 30 deg, on the anterior (-y) side, +z up, at the
    # distance mobivis uses for its box (dims x spacing, centred at 0).
    extent = [n * s for n, s in zip(arr.shape[::-1], spacing)]
    radius = 0.5 * math.sqrt(sum(e * e for e in extent))
    cam = renderer.GetActiveCamera()
    cam.ParallelProjectionOff()
    cam.SetViewAngle(FOVY_DEG)
    cam.SetFocalPoint(0.0, 0.0, 0.0)
    cam.SetPosition(0.0, -fit_distance(radius, width / height), 0.0)
    cam.SetViewUp(0.0, 0.0, 1.0)
    renderer.ResetCameraClippingRange()

    for _ in range(max(args.warmup, 0)):
        rw.Render()
        rw.WaitForCompletion()
    renderer_name = gl_renderer(rw)
    bounds = img.GetBounds()

    times, samples = [], []
    psnr_ref = None
    for k in range(args.frames):
        renderer.ResetCameraClippingRange()
        t0 = time.perf_counter()
        rw.Render()
        rw.WaitForCompletion()
        times.append((time.perf_counter() - t0) * 1000.0)
        samples.append(samples_per_frame(cam, bounds, width, height, step))
        if k == 0 and (args.png or args.reference):
            w2i = vtkWindowToImageFilter()
            w2i.SetInput(rw)
            w2i.SetInputBufferTypeToRGB()
            w2i.ReadFrontBufferOff()
            w2i.ShouldRerenderOff()
            w2i.Update()
            if args.reference:
                got = numpy_support.vtk_to_numpy(w2i.GetOutput().GetPointData().GetScalars())
                got = got.reshape(height, width, -1)[:, :, :3]
                want = read_png_rgb(args.reference)
                if want.shape != got.shape:
                    sys.exit(f"{args.reference}: {want.shape[1]}x{want.shape[0]}, the frame is {width}x{height}")
                psnr_ref = psnr(got, want)
            if args.png:
                os.makedirs(os.path.dirname(os.path.abspath(args.png)), exist_ok=True)
                writer = vtkPNGWriter()
                writer.SetFileName(args.png)
                writer.SetInputConnection(w2i.GetOutputPort())
                writer.Write()
        cam.Azimuth(1.0)
    if renderer_name == "unknown":
        renderer_name = gl_renderer(rw)

    run = {
        "name": "vtk/gpu-raycast",
        "ms_p50": round(percentile(times, 50), 3),
        "ms_p95": round(percentile(times, 95), 3),
        "frames": args.frames,
        "samples_per_frame": round(float(np.mean(samples)), 1) if samples else None,
        "width": width,
        "height": height,
        "input": input_name,
        "mode": args.mode,
        "step_mm": step,
        "psnr_vs_reference": None if psnr_ref is None else round(psnr_ref, 2),
        "samples_note": "upper bound: per ray floor(length in the box / step + 0.5), early termination ignored",
        "vtk_version": vtkVersion.GetVTKVersion(),
    }
    out = {"bench": "volume", "adapter": {"name": renderer_name, "backend": "gl", "tier": "full"}, "runs": [run]}
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(
        f"vtk {run['vtk_version']} on {renderer_name} ({rw.GetClassName()}): {width}x{height} {args.mode}, "
        f"step {step:g} mm, {args.frames} frames: p50 {run['ms_p50']:.1f} ms, p95 {run['ms_p95']:.1f} ms, "
        f"{run['samples_per_frame']:.4g} samples/frame"
        + ("" if psnr_ref is None else f", {psnr_ref:.1f} dB vs {args.reference}")
    )


if __name__ == "__main__":
    main()
