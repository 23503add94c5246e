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

# -- retarget, attach, IK, DQS (issue 10) -------------------------------------

#: FABRIK chain IK: most forward-backward passes, and the end-effector
#: distance (model units) at which a frame counts as solved.
IK_ITERATIONS = 32
IK_TOLERANCE = 1e-6

#: Foot contact (retarget --foot-lock): a source foot is planted while its
#: world speed is below this many hip heights per second ...
FOOT_SPEED = 0.5
#: ... and its height is within this fraction of the hip height of its lowest.
FOOT_HEIGHT = 0.1
#: Frames over which the foot-lock correction fades in before and out after
#: a contact.
FOOT_BLEND_FRAMES = 4
#: Contacts shorter than this many frames are ignored.
FOOT_MIN_FRAMES = 2

#: attach: a part's inverse bind matrix is kept when the bind pose it gives
#: its joint matches the body's within this fraction of the body's size.
BIND_MATCH_REL_TOL = 1e-4

#: Output frame rate of retarget when the source's key rate cannot be told.
RETARGET_FPS = 30.0
