#version 450
// cube_sampler_test.comp - samples a reflection-probe cube array (the level data of
// formats/ktx2.c's kf_ktx2_encode_cube) at a list of directions for tests/test_glsl_sampler.c,
// which compares the texels returned with those formats/cube.h's kf_cube_face_st selects.
// Built twice: as a samplerCubeArray (the imageCubeArray feature) and, with -DKILN_CUBE_VIEWS,
// as one samplerCube per layer (the image's layers 0..5 and 6..11 as two cube views).
// textureLod at level 0: a compute shader has no implicit derivatives, and the cube has one
// level, so texture() in a fragment shader selects the same texel.
layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std430) readonly buffer Dirs { vec4 d[]; };     // direction, layer
layout(set = 0, binding = 1, std430) writeonly buffer Texels { vec4 r[]; };  // one per direction
#ifdef KILN_CUBE_VIEWS
layout(set = 0, binding = 2) uniform samplerCube cube0; // layer 0
layout(set = 0, binding = 3) uniform samplerCube cube1; // layer 1
#else
layout(set = 0, binding = 2) uniform samplerCubeArray cubes;
#endif

void main()
{
	uint i = gl_GlobalInvocationID.x;
	if (i >= uint(d.length()))
		return;
#ifdef KILN_CUBE_VIEWS
	r[i] = d[i].w < 0.5 ? textureLod(cube0, d[i].xyz, 0.0) : textureLod(cube1, d[i].xyz, 0.0);
#else
	r[i] = textureLod(cubes, d[i], 0.0);
#endif
}
