"""Tolerances, limits and defaults, defined once for the library and the CLI."""

#: Default animation selection: the first animation in the file.
ANIMATION = "0"

#: Frames per second of a bake or render when none is given.
FPS = 30.0

#: Frame-grid rounding: (end - start) * fps within this of an integer counts
#: as that integer, so 1 s at 30 fps is 31 frames, not 32.
FRAME_COUNT_EPS = 1e-6

#: Skin weights whose sum differs from 1 by more than this are renormalised
#: (and counted by ``info``). glTF 2.0 3.7.3.3 asks for sums within
#: 2e-7 * (number of non-zero weights) of 1 for float weights; normalised
#: integer weights are exact. We allow a little slack for unsigned-byte
#: weights that were rounded by exporters.
WEIGHT_SUM_TOL = 2e-3

#: glTF 2.0 3.7.3.3's own bound for float weights: the sum may differ from 1
#: by this much per non-zero weight. The writer keeps weights within it as is.
SPEC_WEIGHT_EPS = 2e-7

#: Quaternion dot product above which slerp falls back to normalised lerp.
SLERP_LINEAR_DOT = 0.9995

#: Largest number of bytes an accessor without a bufferView (all zeros, maybe
#: sparse) may decode to. Such accessors cost nothing in the file, so their
#: declared size is the only thing that bounds the allocation.
MAX_ZERO_ACCESSOR_BYTES = 1 << 30

#: Largest number of key frames a bake or render may ask for (frames).
MAX_FRAMES = 1_000_000

#: CPU skinning works on blocks of vertices whose dense (joints x vertices)
#: weight matrix has at most this many elements (64 Mi = 256 MiB float32) ...
SKIN_DENSE_ELEMENTS = 1 << 26

#: ... and on batches of frames whose blended matrices take at most this
#: many bytes.
SKIN_BLOCK_BYTES = 32 << 20

#: GPU and CPU vertices must agree within this fraction of the bounding-box
#: diagonal (issue 3).
GPU_CPU_REL_TOL = 1e-5

#: Relative difference below which baked values count as equal: glTF stores
#: 32-bit floats, so smaller differences do not survive writing anyway.
BAKE_EQUAL_EPS = 2e-7

#: bake -o: where the reduction error is measured by default ("vertices":
#: the skinned and morphed vertices; "joints": joints and offset points).
REDUCE_METRIC = "vertices"

#: bake -o: evenly spread vertices per primitive added to the measuring
#: subset (besides per-joint and per-target extremes) while keys are chosen.
REDUCE_SPREAD_VERTICES = 64

#: bake -o: points (times x measured points) evaluated per chunk, bounding memory.
REDUCE_CHUNK_POINTS = 1 << 21

#: bake -o with the source's key times: a CUBICSPLINE source is sampled at
#: its keys and at this rate for LINEAR candidates (frames per second).
REDUCE_SAMPLE_FPS = 60.0

#: bake -o: with CUBICSPLINE outputs the final error check (and the report)
#: also samples this grid, besides every source key, output key and
#: output-key midpoint: a cubic segment can bulge anywhere (fps).
REDUCE_CUBIC_CHECK_FPS = 60.0

#: bake -o: frames used to derive per-track tolerances (a heuristic; the
#: error itself is always measured on every frame of the check).
REDUCE_HEURISTIC_FRAMES = 2000
