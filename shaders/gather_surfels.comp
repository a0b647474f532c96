#version 450
// gather_surfels.comp - the transfer: each surfel adds, over directions d0 .. d0 + dcount in
// order, |n.d| times the outgoing radiance of the neighbour it sees (sky: 1 in A only; a
// back face: nothing) to egather; with fog (pc.pad2 media), that radiance through the fog of
// the segment between them (bake_common.glsl fog_link). One invocation owns one surfel's sum,
// so the float sums run in direction order and the bytes do not depend on scheduling.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint i = gindex();
	if (i >= pc.n)
		return;
	vec3 n = snrm[i].xyz;
	vec4 acc = egather[i];
	for (uint k = 0u; k < pc.dcount; k++) {
		int v = slinks[(pc.slot + k) * pc.S + i];
		if (v == LINK_BLACK)
			continue;
		vec3 d = dirs[pc.d0 + k].xyz;
		float dn = dot(n, d), cw = abs(dn);
		if (pc.pad2 != 0u) {
			vec3 w = dn > 0.0 ? d : -d;
			acc += cw * fog_link(v, sorig[i].xyz, w, fog_jitter(uint64_t(i) * 3ul, pc.d0 + k));
		} else if (v == LINK_SKY) {
			acc.w += cw; // unit white sky, A only: RGB bakes with the sky black
		} else {
			acc += cw * lout[v];
		}
	}
	egather[i] = acc;
}
