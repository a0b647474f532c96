#version 450
// link_surfels.comp - per surfel: what the ray from its centre along the way its normal
// faces hits first in its home texel's list (pipeline/lists.c kp_lists_link_surfels and
// first_hit), written to slinks[slot * S + surfel].
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint i = gindex();
	if (i >= pc.n)
		return;
	uint o = i * 8u, t = slist[o];
	uint64_t key = uint64_t(slist[o + 5u]) | (uint64_t(slist[o + 6u]) << 32);
	uint b = start[t], e = start[t + 1u];
	// the surfel's own entry in its home run: binary search for its key
	uint lo = b, hi = e;
	while (lo < hi) {
		uint mid = lo + (hi - lo) / 2u;
		if (keys[mid] < key)
			lo = mid + 1u;
		else
			hi = mid;
	}
	vec3 pi = spos[i].xyz, d = pc.d.xyz;
	float nd = dot(snrm[i].xyz, d);
	int link = LINK_BLACK;
	if (nd != 0.0) {
		int step = nd > 0.0 ? 1 : -1;
		vec3 w = float(step) * d;
		link = first_hit(pi, w, dot(pi, w), step, t, int(lo), i, pc.plane_eps);
	}
	slinks[pc.slot * pc.S + i] = link;
}
