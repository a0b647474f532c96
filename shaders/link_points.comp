#version 450
// link_points.comp - per point: what the rays towards +d and -d hit first in its texel's
// list (pipeline/bake/lists.c kp_lists_link_points), into plinks[slot * 2P + 2p + side].
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint p = gindex();
	if (p >= pc.n)
		return;
	vec3 x = points[p].xyz, d = pc.d.xyz;
	uint o = pc.slot * 2u * pc.P + 2u * p;
	int fwd = LINK_SKY, back = LINK_SKY;
	int t = texel_at(x);
	if (t >= 0) {
		float od = dot(x, d);
		uint64_t pk = (uint64_t(depth_key(od)) << 32) | uint64_t(0xffffffffu);
		uint lo = start[t], hi = start[t + 1u], b = lo, e = hi;
		while (lo < hi) { // first key above the point's
			uint mid = lo + (hi - lo) / 2u;
			if (keys[mid] <= pk)
				lo = mid + 1u;
			else
				hi = mid;
		}
		if (lo < e)
			fwd = first_hit(x, d, od, 1, uint(t), int(lo), 0xffffffffu, 0xffffffffu);
		else if (lo > b)
			fwd = first_hit(x, d, od, 1, uint(t), int(e) - 1, 0xffffffffu, 0xffffffffu);
		if (lo > b)
			back = first_hit(x, -d, -od, -1, uint(t), int(lo) - 1, 0xffffffffu, 0xffffffffu);
		else if (lo < e)
			back = first_hit(x, -d, -od, -1, uint(t), int(lo), 0xffffffffu, 0xffffffffu);
	}
	plinks[o] = fwd;
	plinks[o + 1u] = back;
}
