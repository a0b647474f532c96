#version 450
// engine_loader_test.comp - an engine's use of shaders/gi_sample.glsl for
// tests/test_engine_loader.c: every volume of the world bound at once (the textures kiln
// exported as KTX2, the GiVolume constants index.json lists), walked highest priority first
// as gi_sample.glsl's header says, at a list of query points.
#extension GL_GOOGLE_include_directive : require
#include "gi_sample.glsl"

const int MAX_VOLUMES = 5; // 6 samplers each: lavapipe has 32 a stage

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std140) uniform World {
	GiVolume vol[MAX_VOLUMES];  // sorted by priority, highest first (a stable sort)
	vec4 sky[MAX_VOLUMES * 4];  // each volume's wad's sky.json: coefficient c at 4 v + c, RGB
	uint volume_count;
	uint count;                 // queries
	float normal_offset;
} W;
layout(set = 0, binding = 1, std430) readonly buffer Queries { vec4 q[]; };  // point, normal
layout(set = 0, binding = 2, std430) writeonly buffer Results { vec4 r[]; }; // 6 per query
layout(set = 0, binding = 3) uniform sampler3D sh[MAX_VOLUMES * 4];          // 4 v + c
layout(set = 0, binding = 4) uniform usampler3D indirection[MAX_VOLUMES];    // layout 1
layout(set = 0, binding = 5) uniform sampler2D blocks[MAX_VOLUMES];          // layout 1

void main()
{
	uint i = gl_GlobalInvocationID.x;
	if (i >= W.count)
		return;
	vec3 p = q[2 * i].xyz, n = q[2 * i + 1].xyz;
	vec3 pt = gi_offset_point(p, n, W.normal_offset);
	vec4 s[4] = vec4[4](vec4(0.0), vec4(0.0), vec4(0.0), vec4(0.0));
	int hit = -1;
	vec3 local;
	// gi_sample.glsl's walk (every sampler named by a constant index), over the 5 bound
	GI_WALK4(W.vol, W.volume_count, pt, sh, indirection, blocks, local, s, hit)
	GI_WALK_TRY(4, W.vol, W.volume_count, pt, sh, indirection, blocks, local, s, hit)
	vec3 nn = normalize(n);
	int k = max(hit, 0);
	vec3 sky[4] = vec3[4](W.sky[4 * k].rgb, W.sky[4 * k + 1].rgb, W.sky[4 * k + 2].rgb,
		W.sky[4 * k + 3].rgb);
	for (int c = 0; c < 4; c++)
		r[6 * i + c] = s[c];
	r[6 * i + 4] = vec4(gi_bounce_irradiance(s, nn), float(hit));
	r[6 * i + 5] = vec4(gi_total_irradiance(s, sky, nn), gi_sky_visibility(s, nn));
}
