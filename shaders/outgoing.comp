#version 450
// outgoing.comp - each surfel's outgoing radiance from its direct light and (mode 1) the
// irradiance gathered over all directions in the last pass: RGB = Le + albedo / pi * E,
// A = luminance(albedo) / pi * E_sky (pipeline/bake/cpu/bake_cpu.c outgoing_run).
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint i = gindex();
	if (i >= pc.n)
		return;
	const float inv_pi = 0.31830988618379067;
	bool gathered = pc.mode == 1u;
	vec4 al = salb[i], g = egather[i];
	vec3 e = edirect[i].xyz + (gathered ? pc.weight * g.xyz : vec3(0.0));
	vec3 lo = semi[i].xyz + al.xyz * inv_pi * e;
	lout[i] = vec4(lo, gathered ? al.w * inv_pi * pc.weight * g.w : 0.0);
}
