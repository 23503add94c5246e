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

# --- Limits on hostile input (issues 12, 13; README "Limits") --------------
#: Largest .gltf JSON text (or GLB JSON chunk), in bytes. The parsed document
#: costs about ten times this in memory.
MAX_JSON_BYTES = 256 << 20

#: Deepest nesting of JSON arrays and objects anywhere in the document
#: (``extras`` included). glTF itself needs about 8; deeper files are
#: refused at read, so nothing later (copying, writing) can recurse too deep.
MAX_JSON_DEPTH = 64

#: Largest model file and largest external buffer or image file, in bytes
#: (a GLB cannot be larger: its length field is 32 bits).
MAX_FILE_BYTES = 1 << 32

#: Longest relative URI of a buffer or image (data: URIs are bounded by
#: MAX_JSON_BYTES instead); PATH_MAX on Linux.
MAX_URI_CHARS = 4096

#: Most nodes in one file.
MAX_NODES = 1_000_000

#: Most morph targets of one primitive a command may decode (``info``, which
#: decodes none, shows any number).
MAX_MORPH_TARGETS = 4096

#: Largest decoded morph target stack of one primitive and attribute
#: (targets x vertices x 3 float32), in bytes; it is decoded only by the
#: commands that deform (``info`` never decodes morph targets).
MAX_MORPH_BYTES = 2 << 30

#: Most bytes all accessors without a bufferView of one file may decode to
#: together (MAX_ZERO_ACCESSOR_BYTES bounds each one).
MAX_ZERO_FILL_BYTES = 256 << 20

#: Most vertices of a primitive whose POSITION has no bufferView (zeros,
#: maybe sparse), and most indices of one whose indices have none: such a
#: count costs nothing in the file, so without this bound every later step
#: (skinning, caches, rendering) would work on data the file never held.
MAX_ZERO_POSITION_VERTICES = 65_536
