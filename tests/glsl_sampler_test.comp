#version 450
// glsl_sampler_test.comp - runs shaders/gi_sample.glsl over a list of query points for
// tests/test_glsl_sampler.c, which compares the results with formats/sampler.c.
#extension GL_GOOGLE_include_directive : require
#include "gi_sample.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std140) uniform Params {
	GiVolume vol;
	vec4 sky[4];          // sky radiance SH, RGB (w unused)
	mat3 sky_rotation;    // the sky is turned by it first (gi_sky_rotate)
	vec4 probe[4];        // a reflection probe's SH, RGB (gi_probe_scale)
	uint count;
	float normal_offset;
} P;
layout(set = 0, binding = 1) uniform sampler3D tex_sh0;
layout(set = 0, binding = 2) uniform sampler3D tex_sh1;
layout(set = 0, binding = 3) uniform sampler3D tex_sh2;
layout(set = 0, binding = 4) uniform sampler3D tex_sh3;
layout(set = 0, binding = 5, std430) readonly buffer Queries { vec4 q[]; };  // point, normal
layout(set = 0, binding = 6, std430) writeonly buffer Results { vec4 r[]; }; // 8 per query
layout(set = 0, binding = 7) uniform usampler3D tex_indirection; // layout 1 (else 1x1x1)
layout(set = 0, binding = 8) uniform sampler2D tex_blocks;       // layout 1 (else 6x1)

void main()
{
	uint i = gl_GlobalInvocationID.x;
	if (i >= P.count)
		return;
	vec3 p = q[2 * i].xyz, n = q[2 * i + 1].xyz;
	vec3 pt = gi_offset_point_flags(p, n, P.normal_offset, uint(q[2 * i + 1].w)); // w: flags
	vec3 local;
	bool inside = gi_volume_local(P.vol, pt, local);
	vec4 sh[4];
	if (P.vol.indirection.w == 1)
		gi_sample_volume_indirect(P.vol, tex_indirection, tex_blocks, tex_sh0, tex_sh1, tex_sh2,
			tex_sh3, local, sh);
	else
		gi_sample_volume(P.vol, tex_sh0, tex_sh1, tex_sh2, tex_sh3, local, sh);
	vec3 nn = normalize(n);
	vec3 sky0[4] = vec3[4](P.sky[0].rgb, P.sky[1].rgb, P.sky[2].rgb, P.sky[3].rgb), sky[4];
	gi_sky_rotate(sky0, P.sky_rotation, sky);
	for (int c = 0; c < 4; c++)
		r[8 * i + c] = sh[c];
	r[8 * i + 4] = vec4(gi_bounce_irradiance(sh, nn), inside ? 1.0 : 0.0);
	vec3 total = gi_total_irradiance(sh, sky, nn);
	r[8 * i + 5] = vec4(total, gi_sky_visibility(sh, nn));
	vec3 probe[4] = vec3[4](P.probe[0].rgb, P.probe[1].rgb, P.probe[2].rgb, P.probe[3].rgb);
	r[8 * i + 6] = vec4(gi_probe_scale(total, probe, nn), 0.0);
	r[8 * i + 7] = vec4(gi_fog_inscatter(sh, sky), 0.0);
}
