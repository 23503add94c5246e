"""OpenGL shared by render and GPU skinning: the one context, shader loading,
primitives on the GPU, the joint texture and transform-feedback deformation.
The only package (with ``render/``) that imports moderngl."""
