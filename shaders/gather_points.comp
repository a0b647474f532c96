#version 450
// gather_points.comp - the resolve: each point adds, over directions d0 .. d0 + dcount in
// order, the radiance arriving from +d and from -d (outgoing radiance of the linked surfel,
// sky 1 in A, black) projected onto L1 SH: Y(d) L(+d) + Y(-d) L(-d); with fog (pc.pad2
// media), that radiance through the fog of the segment (bake_common.glsl fog_link).
// pc.mode 1: the points are the fog's nodes, which sum band 0 alone, L(+d) + L(-d), into
// shacc[4p] (their fluence); pc.pad1: the index of the chunk's first point (the jitter's).
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

const float Y0 = 0.28209479177387814;
const float Y1 = 0.48860251190291992;

vec4 seen(int v)
{
	return v >= 0 ? lout[v] : v == LINK_SKY ? vec4(0.0, 0.0, 0.0, 1.0) : vec4(0.0);
}

void main()
{
	uint p = gindex();
	if (p >= pc.n)
		return;
	bool nodes = pc.mode == 1u;
	if (nodes && !fog_node_read(p))
		return; // no tap reads it (fog.h kp_fog_nodes.read)
	vec3 x = points[p].xyz;
	// the jitter streams of bake_cpu.c: points 3i + 1, fog nodes 3i + 2
	uint64_t ji = uint64_t(pc.pad1 + p) * 3ul + (nodes ? 2ul : 1ul);
	vec4 a0 = shacc[p * 4u], a1 = shacc[p * 4u + 1u], a2 = shacc[p * 4u + 2u], a3 = shacc[p * 4u + 3u];
	for (uint k = 0u; k < pc.dcount; k++) {
		vec3 d = dirs[pc.d0 + k].xyz;
		uint o = (pc.slot + k) * 2u * pc.P + 2u * p;
		vec4 lp, lm;
		if (pc.pad2 != 0u) {
			float u = fog_jitter(ji, pc.d0 + k);
			lp = fog_link(plinks[o], x, d, u);
			lm = fog_link(plinks[o + 1u], x, -d, u);
		} else {
			lp = seen(plinks[o]);
			lm = seen(plinks[o + 1u]);
		}
		vec4 sum = lp + lm, dif = lp - lm;
		if (nodes) {
			a0 += sum;
			continue;
		}
		a0 += Y0 * sum;
		a1 += (Y1 * d.y) * dif;
		a2 += (Y1 * d.z) * dif;
		a3 += (Y1 * d.x) * dif;
	}
	shacc[p * 4u] = a0;
	if (nodes)
		return;
	shacc[p * 4u + 1u] = a1;
	shacc[p * 4u + 2u] = a2;
	shacc[p * 4u + 3u] = a3;
}
