"""Array <-> bytes encoders for sample members. Clips are stored as one "tall" image per modality:
T frames stacked vertically ([T*H, W, C]), so a clip is one PNG decode, not T of them.

Every decoder checks what it gets and raises ValueError with what was expected; callers add the
shard and sample names.
"""

from __future__ import annotations

import io
import struct

import cv2
import numpy as np

DEPTH_METRIC_STEP_M = 1e-4   # 0.1 mm quantisation step: error <= 0.05 mm
FLOW_STEP_PX = 1.0 / 64      # optical-flow quantisation step: error <= 1/128 px
FLOW_ZERO = 32768            # the 16-bit level of zero flow; levels cover [-512, 512) px
Q_MAX = 65535                # uint16; q = 0 marks an invalid pixel

# PNG row filters. libpng's default tries all five per row; one fixed filter halves the encoding
# time at about the same size (256x256 suite frames, docs/design/encodings.md): SUB for images, depth and
# masks, UP for normals (smooth along columns as much as rows). Any PNG reader decodes any filter.
# OpenCV before 4.10 has no filter option and keeps its default.
FILTER_SUB = getattr(cv2, "IMWRITE_PNG_FILTER_SUB", None)
FILTER_UP = getattr(cv2, "IMWRITE_PNG_FILTER_UP", None)
# zlib strategies. Run-length matching (Z_RLE) suits filtered normals and instance ids, whose
# residuals repeat: smaller and faster than the default LZ77 search there, but larger for RGB and
# depth (docs/design/encodings.md).
STRATEGY_DEFAULT = cv2.IMWRITE_PNG_STRATEGY_DEFAULT
STRATEGY_RLE = cv2.IMWRITE_PNG_STRATEGY_RLE


def encode_png(frames: np.ndarray, level: int = 1, png_filter: int | None = FILTER_SUB,
               strategy: int = STRATEGY_DEFAULT) -> bytes:
    """[T,H,W] or [T,H,W,C] uint8/uint16 frames -> one tall PNG. Channel order is kept as given
    (RGB stays RGB in the file: OpenCV's BGR default is undone here)."""
    T, H, W = frames.shape[:3]
    img = np.ascontiguousarray(frames).reshape(T * H, W, *frames.shape[3:])
    if img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)   # one SIMD pass (a [..., ::-1] copy is slower)
    params = [cv2.IMWRITE_PNG_COMPRESSION, level, cv2.IMWRITE_PNG_STRATEGY, strategy]
    if png_filter is not None and hasattr(cv2, "IMWRITE_PNG_FILTER"):
        params += [cv2.IMWRITE_PNG_FILTER, png_filter]
    ok, buf = cv2.imencode(".png", img, params)
    if not ok:
        raise ValueError(f"PNG encoding failed for frames of shape {frames.shape}")
    return buf.tobytes()


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}   # colour type -> channels as OpenCV decodes them


def png_header(data: bytes) -> tuple[int, int, int, int]:
    """(rows, cols, channels, bytes per channel) from a PNG's IHDR chunk, without decoding."""
    if len(data) < 33 or data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR":
        raise ValueError("not a PNG (no PNG signature and IHDR chunk)")
    cols, rows, bit_depth, colour = struct.unpack(">IIBB", data[16:26])
    if colour not in _PNG_CHANNELS:
        raise ValueError(f"PNG colour type {colour} is not valid")
    return rows, cols, _PNG_CHANNELS[colour], 2 if bit_depth == 16 else 1


def check_png_header(data: bytes, rows: int, cols: int, channels: int, dtype) -> None:
    """Refuse a PNG whose header contradicts the expected image before anything is allocated
    (a few hundred bytes can claim 20000x20000 pixels)."""
    got = png_header(data)
    want = (rows, cols, channels, np.dtype(dtype).itemsize)
    if got != want:
        raise ValueError(f"PNG header says {got[0]}x{got[1]} pixels, {got[2]} channel(s) of "
                         f"{8 * got[3]} bits; expected {rows}x{cols}, {channels} of {8 * want[3]} bits")


def decode_png(data: bytes, num_frames: int, channels: int, dtype,
               frame_hw: tuple[int, int] | None = None) -> np.ndarray:
    """Tall PNG -> [T,H,W] (channels 1) or [T,H,W,C]; checks dtype, channels and divisibility.
    With `frame_hw` the header must match T*H x W exactly, checked before decoding."""
    if frame_hw is not None:
        check_png_header(data, num_frames * frame_hw[0], frame_hw[1], channels, dtype)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError("not a decodable PNG")
    got_c = 1 if img.ndim == 2 else img.shape[2]
    if img.dtype != dtype or got_c != channels or img.shape[0] % num_frames:
        raise ValueError(f"PNG is {img.shape} {img.dtype}, expected {num_frames} stacked frames "
                         f"with {channels} channel(s) of {np.dtype(dtype)}")
    if channels == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)  # one SIMD pass; a [..., ::-1] view costs a copy later
    H = img.shape[0] // num_frames
    return img.reshape(num_frames, H, *img.shape[1:])


def encode_npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def npy_header(data: bytes) -> tuple[tuple[int, ...], np.dtype]:
    """(shape, dtype) from an npy header, without reading the array."""
    f = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(f)
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
            np.lib.format.read_array_header_2_0
        shape, _, dtype = read(f)
    except (ValueError, EOFError, SyntaxError, TypeError) as exc:
        raise ValueError(f"not a valid npy header ({exc})") from None
    return shape, dtype


def decode_npy(data: bytes, shape: tuple[int, ...] | None = None, dtype=None) -> np.ndarray:
    """npy bytes -> array; never unpickles (shards may be untrusted). With `shape`/`dtype` the
    header must match, checked before the array is allocated (a header can claim any shape)."""
    if shape is not None or dtype is not None:
        got_shape, got_dtype = npy_header(data)
        if (shape is not None and tuple(got_shape) != tuple(shape)) or \
                (dtype is not None and got_dtype != np.dtype(dtype)):
            raise ValueError(f"npy header says {list(got_shape)} {got_dtype}, expected "
                             f"{list(shape) if shape is not None else 'any shape'} "
                             f"{np.dtype(dtype) if dtype is not None else ''}".rstrip())
    return np.load(io.BytesIO(data), allow_pickle=False)


def _masked_range(depth: np.ndarray, valid: np.ndarray) -> tuple[float, float]:
    """(min, max) of depth where valid, in one SIMD pass (no masked copy) for float32/64 depth."""
    if depth.dtype in (np.float32, np.float64) and depth.ndim >= 2:
        d = np.ascontiguousarray(depth).reshape(-1, depth.shape[-1])
        m = np.ascontiguousarray(valid).reshape(d.shape).view(np.uint8)
        lo, hi = cv2.minMaxLoc(d, m)[:2]
        return float(lo), float(hi)
    return float(depth[valid].min()), float(depth[valid].max())


def depth_quantisation(depth: np.ndarray, valid: np.ndarray, kind: str) -> tuple[float, float] | None:
    """(offset, step) for a 16-bit PNG of this depth clip, or None if it does not fit 16 bits
    at the documented accuracy (then the clip is stored as float32 .npy)."""
    if not valid.any():
        return 0.0, DEPTH_METRIC_STEP_M
    lo, hi = _masked_range(depth, valid)
    if kind == "metric":
        step = DEPTH_METRIC_STEP_M
        offset = np.floor(lo / step) * step
        return (offset, step) if (hi - offset) / step + 1 <= Q_MAX - 0.5 else None
    # Affine-invariant kinds: span the clip's own range (error <= half a step = 7.6e-6 of the range).
    step = (hi - lo) / (Q_MAX - 1) if hi > lo else 1.0
    return lo, step


def depth_levels(depth: np.ndarray, valid: np.ndarray, offset: float, step: float) -> np.ndarray:
    """The uint16 levels a depth PNG stores: q = round((d - offset) / step) + 1, 0 where invalid."""
    # One SIMD pass: q = saturate(round(d / step + 1 - offset / step)), in float64 so that the
    # rounding to the 0.1 mm step is exact for float32 depths.
    d = np.ascontiguousarray(depth, np.float64).reshape(-1, depth.shape[-1])
    q = cv2.addWeighted(d, 1.0 / step, d, 0.0, 1.0 - offset / step, dtype=cv2.CV_16U)
    q = q.reshape(depth.shape)
    q[~valid] = 0
    return q


def level_counts(q: np.ndarray) -> np.ndarray:
    """How many pixels hold each of the 65536 levels (int64 [65536]); one pass, no sort."""
    if q.size >= 2**24:   # calcHist counts in float32, exact only below 2**24 per bin
        return np.bincount(q.ravel(), minlength=Q_MAX + 1).astype(np.int64)
    img = np.ascontiguousarray(q, np.uint16).reshape(-1, q.shape[-1])
    hist = cv2.calcHist([img], [0], None, [Q_MAX + 1], [0, Q_MAX + 1])   # 10x np.bincount's speed
    return hist.ravel().astype(np.int64)


def encode_depth_png(depth: np.ndarray, valid: np.ndarray, offset: float, step: float) -> bytes:
    return encode_png(depth_levels(depth, valid, offset, step))


def decode_depth_png(data: bytes, num_frames: int, offset: float, step: float, frame_hw=None):
    """-> (depth float32 [T,H,W] with 0 where invalid, valid bool [T,H,W])."""
    q = decode_png(data, num_frames, 1, np.uint16, frame_hw)
    valid = q > 0
    # float32 arithmetic: its rounding (< 1 um below 10 m) is far under the 0.05 mm quantisation.
    depth = q.astype(np.float32)
    depth *= np.float32(step)
    depth += np.float32(offset - step)
    depth[~valid] = 0.0
    return depth, valid


def encode_normal_png(normal: np.ndarray) -> bytes:
    """Unit normals [T,H,W,3] in [-1,1] -> 16-bit RGB PNG, q = round((n+1)/2*65535); a zero
    (invalid) normal becomes q = 32768 and decodes to a vector of length < 1e-4."""
    # One SIMD pass (multiply, add, round, saturate to [0, 65535]); float32 is exact enough: q
    # needs 17 bits of a 24-bit mantissa.
    n = np.ascontiguousarray(normal, np.float32)
    flat = n.reshape(-1, n.shape[-2], 3)
    q = cv2.addWeighted(flat, 0.5 * Q_MAX, flat, 0.0, 0.5 * Q_MAX, dtype=cv2.CV_16U)
    return encode_png(q.reshape(normal.shape), png_filter=FILTER_UP, strategy=STRATEGY_RLE)


def decode_normal_png(data: bytes, num_frames: int, frame_hw=None) -> np.ndarray:
    n = decode_png(data, num_frames, 3, np.uint16, frame_hw).astype(np.float32)
    n *= np.float32(2.0 / Q_MAX)
    n -= np.float32(1.0)
    return n


def flow_fits_png16(flow: np.ndarray) -> bool:
    """Whether flow [T,H,W,2] fits the 16-bit levels: finite and within [-512, 512) px."""
    lo, hi = -FLOW_ZERO * FLOW_STEP_PX, (Q_MAX - FLOW_ZERO) * FLOW_STEP_PX
    return bool(np.isfinite(flow).all() and flow.min(initial=0.0) >= lo and flow.max(initial=0.0) <= hi)


def encode_flow_png(flow: np.ndarray) -> bytes:
    """Flow [T,H,W,2] in pixels -> 16-bit PNG of q = round(flow / FLOW_STEP_PX) + FLOW_ZERO, planar:
    frame t's u plane, then its v plane ([2*T*H, W]); zero flow (most of a static scene) is exact."""
    if flow.ndim != 4 or flow.shape[-1] != 2:
        raise ValueError(f"flow must be [T,H,W,2], got {flow.shape}")
    if not flow_fits_png16(flow):
        raise ValueError("flow is not finite or outside [-512, 512) px: store it as npy")
    planes = np.ascontiguousarray(np.moveaxis(flow, -1, 1), np.float32)        # [T,2,H,W]
    q = np.rint(planes / np.float32(FLOW_STEP_PX)) + np.float32(FLOW_ZERO)
    T, _, H, W = planes.shape
    return encode_png(q.astype(np.uint16).reshape(2 * T, H, W), png_filter=FILTER_UP)


def decode_flow_png(data: bytes, num_frames: int, step: float = FLOW_STEP_PX,
                    frame_hw=None) -> np.ndarray:
    q = decode_png(data, 2 * num_frames, 1, np.uint16, frame_hw)               # [2T,H,W]
    planes = (q.astype(np.float32) - np.float32(FLOW_ZERO)) * np.float32(step)
    return np.ascontiguousarray(np.moveaxis(planes.reshape(num_frames, 2, *q.shape[1:]), 1, -1))


def encode_h264(rgb: np.ndarray, fps: float, crf: int = 18) -> bytes:
    """[T,H,W,3] uint8 -> H.264 MP4 (PyAV/libx264). threads=1 keeps the bytes deterministic."""
    import av  # optional extra "video"; imported here so the parent process never touches PyAV

    T, H, W, _ = rgb.shape
    if H % 2 or W % 2:
        raise ValueError(f"h264 needs even width and height, got {W}x{H}")
    buf = io.BytesIO()
    with av.open(buf, mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=_fps_fraction(fps))
        stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
        stream.thread_count = 1
        stream.options = {"crf": str(crf), "preset": "medium", "threads": "1"}
        for frame in rgb:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
        container.mux(stream.encode(None))
    return buf.getvalue()


def decode_h264(data: bytes, num_frames: int, frame_hw=None) -> np.ndarray:
    """H.264 MP4 -> [T,H,W,3] uint8. With `frame_hw` the stream's size must match before any frame
    is decoded; decoding stops after one frame more than expected (no unbounded frame count)."""
    import av

    frames = []
    with av.open(io.BytesIO(data), mode="r") as container:
        if not container.streams.video:
            raise ValueError("mp4 has no video stream")
        ctx = container.streams.video[0].codec_context
        if frame_hw is not None and (ctx.height, ctx.width) != tuple(frame_hw):
            raise ValueError(f"video is {ctx.height}x{ctx.width}, expected {frame_hw[0]}x{frame_hw[1]}")
        for f in container.decode(video=0):
            if frame_hw is not None and (f.height, f.width) != tuple(frame_hw):
                raise ValueError(f"video frame {len(frames)} is {f.height}x{f.width}, expected "
                                 f"{frame_hw[0]}x{frame_hw[1]}")
            frames.append(f.to_ndarray(format="rgb24"))
            if len(frames) > num_frames:
                break
    if len(frames) != num_frames:
        raise ValueError(f"video has {len(frames)} frames, expected {num_frames}")
    return np.stack(frames)


def _fps_fraction(fps: float):
    from fractions import Fraction

    return Fraction(fps).limit_denominator(1001)
