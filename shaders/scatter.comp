#version 450
// scatter.comp - list build step 3: each surfel's 64-bit key (centre depth key, facing bit,
// index: pipeline/lists.c) into a slot of every texel of its box, in key_tmp with the
// entry's texel. Which slot within a run depends on atomics scheduling; sort.comp orders
// each run by key, a total order, so the lists do not. Entries past pc.cap are dropped: the
// host sees the total over the capacity, grows the buffers and builds the direction again.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint i = gindex();
	if (i >= pc.n)
		return;
	vec3 p = spos[i].xyz, nr = snrm[i].xyz;
	float depth = dot(p, pc.d.xyz);
	uint facing = dot(nr, pc.d.xyz) > 0.0 ? 1u : 0u;
	uint64_t key = (uint64_t(depth_key(depth)) << 32) | uint64_t((facing << 31) | i);
	uint o = i * 8u;
	slist[o + 5u] = uint(key);
	slist[o + 6u] = uint(key >> 32);
	uint x0 = slist[o + 1u], y0 = slist[o + 2u], x1 = slist[o + 3u], y1 = slist[o + 4u];
	for (uint y = y0; y <= y1; y++)
		for (uint x = x0; x <= x1; x++) {
			uint t = y * pc.w + x;
			uint slot = atomicAdd(cursor[t], 1u);
			if (slot < pc.cap) {
				key_tmp[slot] = key;
				entry_texel[slot] = t;
			}
		}
}
