#version 450
// gather_surfels.comp - the transfer: each surfel adds, over directions d0 .. d0 + dcount in
// order, |n.d| times the outgoing radiance of the neighbour it sees (sky: 1 in A only; a
// back face: nothing) to egather. One invocation owns one surfel's sum, so the float sums
// run in direction order and the bytes do not depend on scheduling.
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
		float cw = abs(dot(n, dirs[pc.d0 + k].xyz));
		if (v == LINK_SKY)
			acc.w += cw; // unit white sky, A only: RGB bakes with the sky black
		else
			acc += cw * lout[v];
	}
	egather[i] = acc;
}
