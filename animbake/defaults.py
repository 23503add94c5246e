"""Tolerances, limits and defaults, defined once for the library and the CLI."""

#: Default animation selection: the first animation in the file.
ANIMATION = "0"

#: Frames per second of a bake or render when none is given.
FPS = 30.0

#: Frame-grid rounding: (end - start) * fps within this of an integer counts
#: as that integer, so 1 s at 30 fps is 31 frames, not 32.
FRAME_COUNT_EPS = 1e-6

#: glTF 2.0 3.7.3.3's own bound for float weights: the sum may differ from 1
#: by this much per non-zero weight. The one weight rule (skin/weights.py):
#: rows within it are kept as they are, every other row is renormalised (and
#: counted by ``info``) by the evaluator (CPU and GPU) and the writer alike.
SPEC_WEIGHT_EPS = 2e-7

#: Quaternion dot product above which slerp falls back to normalised lerp.
SLERP_LINEAR_DOT = 0.9995

#: Largest number of bytes an accessor without a bufferView (all zeros, maybe
#: sparse) may decode to. Such accessors cost nothing in the file, so their
#: declared size is the only thing that bounds the allocation.
MAX_ZERO_ACCESSOR_BYTES = 1 << 30

#: Largest number of key frames a bake or render may ask for (frames).
MAX_FRAMES = 1_000_000

#: Highest ``--fps`` accepted (frames per second).
MAX_FPS = 10_000.0

#: Largest ``|--start|``, ``|--end|`` and ``|--time|`` accepted (seconds, about 115 days).
MAX_SECONDS = 1e7

#: An evaluation (pose and world matrices of every node at every frame) may
#: take at most this fraction of the memory the system reports available.
MEMORY_FRACTION = 0.8

#: Requests smaller than this are never refused by the memory check: it is
#: there to stop impossible requests at once, and the estimate of what is
#: available (RLIMIT_AS in particular counts reserved address space) is too
#: coarse to judge a few MiB.
MEMORY_CHECK_MIN_BYTES = 64 << 20

#: CPU skinning works on blocks of vertices whose dense (joints x vertices)
#: weight matrix has at most this many elements (64 Mi = 256 MiB float32) ...
SKIN_DENSE_ELEMENTS = 1 << 26

#: ... and on batches of frames whose blended matrices take at most this
#: many bytes.
SKIN_BLOCK_BYTES = 32 << 20

#: GPU and CPU vertices must agree within this fraction of the bounding-box
#: diagonal.
GPU_CPU_REL_TOL = 1e-5

#: Relative difference below which baked values count as equal: glTF stores
#: 32-bit floats, so smaller differences do not survive writing anyway.
BAKE_EQUAL_EPS = 2e-7

# --- Limits on hostile input --------------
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

#: Most bytes the compressed data of one file (meshopt bufferViews, Draco
#: primitives) may decode to, all together: checked against the declared
#: sizes before anything is decoded.
MAX_DECODED_BYTES = 2 << 30

#: bake -o --compress meshopt: the share of the tolerance the key reduction
#: may spend; the rest is left to the filters' quantisation (the error of the
#: decoded output is measured and kept within the whole tolerance)
COMPRESS_REDUCE_SHARE = 0.7
#: a precision is accepted when its decoded error is within tolerance x this
COMPRESS_TOLERANCE_SLACK = 1.0

#: Most vertices of a primitive whose POSITION has no bufferView (zeros,
#: maybe sparse), and most indices of one whose indices have none: such a
#: count costs nothing in the file, so without this bound every later step
#: (skinning, caches, rendering) would work on data the file never held.
MAX_ZERO_POSITION_VERTICES = 65_536

#: The vertex cache streams frames in chunks of at most this many bytes of
#: positions (all primitives together): the memory bound of a bake, whatever
#: its length.
VERTEX_CHUNK_BYTES = 32 << 20
# -- render ---------------------------------------------------

#: Automatic framing: fraction of the frame left free on each side.
CAMERA_MARGIN = 0.05

#: The automatic camera is fitted to the whole clip's vertices sampled at
#: this rate (whatever --fps says, so a still and a sequence share a camera),
#: at most this many times over the clip ...
CAMERA_SAMPLE_FPS = 60.0
CAMERA_MAX_SAMPLES = 600

#: ... and at most this many vertex positions in all (fewer times for big
#: meshes; a turntable, fitted over 36 orbit angles, takes fewer).
CAMERA_MAX_POINTS = 20_000_000
CAMERA_MAX_POINTS_TURNTABLE = 2_000_000

#: The fit finds its points in two passes (render/fit.py): every vertex at
#: a few of those times (at most this many positions), then only the
#: vertices highest along each of the fit's directions (this many per
#: direction and primitive) at every time.
CAMERA_COARSE_POINTS = 1_000_000
CAMERA_CANDIDATES = 64

#: A looping GIF/WebP/APNG leaves out its last frame when the clip's end pose
#: equals its start within this (world matrices: relative to the scene's
#: size; morph weights: absolute).
LOOP_POSE_TOLERANCE = 1e-6

#: Largest width x height x MSAA samples a render may ask for (2 GiB of
#: colour + depth at 8 bytes per sample).
RENDER_MAX_PIXEL_SAMPLES = 1 << 28

#: PNG zlib level (0-9) of rendered frames. Level 1 (deflated run-length, see
#: rendering.muxers.encode_png) encodes a 512x512 CesiumMan frame in ~3 ms against
#: ~9 ms at level 6 (Pillow's default), for files ~12% larger; a render farm's frames
#: are written once and re-encoded later, so speed comes first (``--png-compression 9``
#: for the smallest files).
PNG_COMPRESSION = 1

#: Threads encoding frames while the next ones render, and frames waiting
#: for them at most (memory stays flat: a few frames).
ENCODE_THREADS = 2
ENCODE_QUEUE = 4

#: --time/--end may pass the clip's end by this much (float32 key times).
CLIP_END_SLACK = 1e-6

#: animbake batch: models a worker process keeps loaded across tasks.
BATCH_MODEL_CACHE = 16

#: animbake batch: a render split by default gets chunks of at least this many frames ...
BATCH_MIN_CHUNK = 8

#: ... and the batch aims at this many tasks per worker (load balance vs overhead).
BATCH_TASKS_PER_WORKER = 3

#: animbake batch --scheduler tcp://...: seconds to keep trying to reach the scheduler.
BATCH_CONNECT_TIMEOUT = 30
# -- retarget, attach, IK, DQS -------------------------------------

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

#: attach: warn when a part's bind scale (its bone lengths, else its joints'
#: matrix scale) differs from the body's by more than this factor either way.
ATTACH_SCALE_WARN = 2.0

#: bake --vat: the widest texture written by default; more vertices wrap onto
#: further rows of the same frame (Houdini's and OpenVAT's layout). 8192 is
#: within what every common engine and GPU loads.
VAT_MAX_WIDTH = 8192
#: bake --vat: the largest texture side the common engines accept (a wider
#: --vat-width is refused, a taller texture is warned about).
VAT_TEXTURE_LIMIT = 16384

#: Output frame rate of retarget when the source's key rate cannot be told.
RETARGET_FPS = 30.0
#: retarget --scale-root auto keeps the ground contact through the joints below
#: the hips that are within this fraction of the hip height of the lowest one
#: at bind (feet, toes; a quadruped's four paws).
GROUND_JOINT_HEIGHT = 0.15
#: bake -o: where the reduction error is measured by default ("vertices":
#: the skinned and morphed vertices; "joints": joints and offset points).
REDUCE_METRIC = "vertices"

#: bake -o: evenly spread vertices per primitive added to the measuring
#: subset (besides per-joint and per-target extremes) while keys are chosen.
REDUCE_SPREAD_VERTICES = 64

#: bake -o: bytes of the largest array of one evaluation chunk (the world
#: matrices, or a morphed primitive's positions): small chunks bound memory,
#: let a failing attempt stop early, and stay under the allocator's mmap
#: threshold, so chunk after chunk reuses memory instead of faulting in new pages.
REDUCE_CHUNK_BYTES = 4 << 20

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

#: While ``bake -o --fps N`` refines a clip, its resampled tracks (float64,
#: every grid frame) are held about this many times over (measured 2.2x on a
#: 400-channel, 900k-frame clip); the memory check before resampling uses it.
REDUCE_TRACK_COPIES = 3

#: Bytes of evaluated frames (world matrices, probes; no vertices) that key
#: reduction keeps between its attempts: the source's at the base times and,
#: when three copies fit, the current and the best attempt's (at most a
#: quarter of the available memory).
REDUCE_CACHE_BYTES = 1 << 30

#: Bins of the histogram of every final-check error (0 to twice the
#: tolerance) from which the report's 99th percentile is read: it is exact
#: to 2 T / REDUCE_HIST_BINS, rounded up.
REDUCE_HIST_BINS = 1 << 12

#: Compiled skeleton evaluation (skeleton/compiled.py): matrices (frames x
#: nodes or joints) per worker thread below which fewer threads are used.
WORLD_THREAD_MATRICES = 16384

#: Compiled clip sampling (anim/compiled.py): threads are used once
#: sample times x channels reaches this (below it one call is faster).
INTERP_THREAD_SAMPLES = 1 << 15

#: Key selection (bake/keys.py): inner samples whose error is within
#: REFINE_TIE_REL x the segment's worst error + REFINE_TIE_TOL x the track's
#: tolerance of that worst error are ties, and the first of them becomes the
#: key. Errors that equal to the last bits (symmetric motion) then pick the
#: same key whichever libm or SIMD rounded them (numpy oracle and C kernel).
REFINE_TIE_REL = 1e-12
REFINE_TIE_TOL = 1e-9

#: ``bake -o`` with a tolerance above 0: KHR_animation_pointer material,
#: camera and light tracks (LINEAR) keep the fewest keys whose linear
#: interpolation stays within these of the source at every source key
#: (docs/animation-pointer.md). Colours (baseColorFactor, emissiveFactor,
#: light colour), linear: half an 8-bit step.
POINTER_TOL_COLOR = 0.5 / 255
#: Angles in radians (texture rotation, yfov, spot cone angles): 0.01 degree.
POINTER_TOL_ANGLE = 0.01 * 3.141592653589793 / 180
#: Unit factors (metallic, roughness, alpha cutoff, occlusion strength,
#: normal scale).
POINTER_TOL_FACTOR = 1e-3
#: Texture coordinates (KHR_texture_transform offset and scale): a tenth of
#: a texel of a 4096-texel texture.
POINTER_TOL_UV = 0.1 / 4096
#: Lengths and unbounded magnitudes (znear, zfar, xmag, ymag, light range,
#: intensity, emissive strength, aspect ratio): relative to the largest
#: magnitude of the track.
POINTER_TOL_RELATIVE = 1e-4

#: ``render --lights file``: the most KHR_lights_punctual lights drawn (the
#: first ones in scene order; more is a warning), and the ambient term kept
#: under them, as a fraction of the base colour (a review render of a scene
#: lit by one spot should not be black outside its cone).
RENDER_MAX_LIGHTS = 8
RENDER_FILE_LIGHTS_AMBIENT = 0.05

#: ``render --lights default``, the review rig, as fractions a white Lambert
#: surface facing each light reflects: a key and a fill directional light
#: (illuminance pi x the fraction, fixed to the camera), the radiance of the
#: uniform ambient environment (diffuse and specular, scaled by occlusion), and
#: a white rim term ``RIM x (1 - n.v)^3`` that outlines the silhouette.
RENDER_REVIEW_KEY = 0.85
RENDER_REVIEW_FILL = 0.3
RENDER_REVIEW_AMBIENT = 0.25
RENDER_REVIEW_RIM = 0.15

#: ``render --camera``: a camera whose own aspect ratio (perspective
#: ``aspectRatio``, orthographic ``xmag / ymag``) differs from ``--size``'s by
#: more than this relative amount is warned about (the image is stretched).
RENDER_CAMERA_ASPECT_TOLERANCE = 1e-3

#: KHR_animation_pointer: unsupported pointer patterns warned one by one (the
#: rest in one line; ``info`` lists every one).
POINTER_WARN_PATTERNS = 20

# -- side files and batch limits (docs/hostile-input.md) ---------------------
#: Largest --load-camera or --map file, in bytes (a camera file is under 1 KiB).
MAX_SIDE_FILE_BYTES = 16 << 20

#: Largest batch jobs file, in bytes.
MAX_JOBS_FILE_BYTES = 64 << 20

#: Longest job line (or JSON/YAML args string), in characters.
MAX_JOB_LINE_CHARS = 65536

#: Most digits of an integer in a side file: anything longer cannot be a
#: double (1.8e308) and no count animbake takes comes near it.
MAX_SIDE_INT_DIGITS = 308

#: Memory one batch worker process needs at least (an idle worker with its
#: GL context and one model measured 180-256 MB): --workers is capped by it.
BATCH_WORKER_BYTES = 256 << 20

#: File descriptors one batch worker costs the main process (pipes, the
#: pool's queues), and what the main process needs besides.
BATCH_WORKER_FDS = 6
BATCH_BASE_FDS = 24

#: animbake batch --scheduler tcp://...: seconds the whole handshake with the
#: scheduler may take (connect, identify, first reply).
BATCH_HANDSHAKE_TIMEOUT = 30

#: Longest error line animbake prints; longer quoted values are shortened
#: with an ellipsis and their length.
MAX_ERROR_CHARS = 500

#: More batch workers than this per CPU only wait for each other.
BATCH_WORKERS_PER_CPU = 8

#: Under ``ulimit -v``, a native library (pxr) must find this multiple of the
#: address space its import takes still free: using it takes more than loading it.
NATIVE_LIBRARY_MARGIN = 1.1

#: Under ``ulimit -v``: address space that must be left once a model is read
#: (BLAS buffers, the GL driver, the outputs' working set).
MIN_ADDRESS_HEADROOM = 192 << 20
