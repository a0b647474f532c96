#version 450
// scatter.comp - list build step 3: each surfel's 64-bit key (centre depth key, facing bit,
// index: pipeline/bake/lists.c) into a slot of every texel of its box, in key_tmp with the
// entry's texel, and its depth extent into each texel's reach by atomic max. Mode 0 per
// surfel (key, and the box unless it is big), mode 1 per row of a big box (project.comp).
// Which slot within a run depends on atomics scheduling; sort.comp orders each run by key, a
// total order, so the lists do not; a max does not depend on the order either. Entries past
// pc.cap are dropped: the host sees the total over the capacity, grows the buffers and
// builds the direction again.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void scatter_row(uint o, uint y)
{
	uint64_t key = uint64_t(slist[o + 5u]) | (uint64_t(slist[o + 6u]) << 32);
	uint rd = slist[o + 7u];
	uint x0 = slist[o + 1u], x1 = slist[o + 3u];
	for (uint x = x0; x <= x1; x++) {
		uint t = y * pc.w + x;
		atomicMax(treach[t], rd);
		uint slot = atomicAdd(cursor[t], 1u);
		if (slot < pc.cap) {
			key_tmp[slot] = key;
			entry_texel[slot] = t;
		}
	}
}

void main()
{
	uint it = gindex();
	if (it >= pc.n)
		return;
	if (pc.mode == 1u) {
		uint o = items[it * 2u] * 8u;
		uint y = slist[o + 2u] + items[it * 2u + 1u];
		if (box_is_big(o) && y <= slist[o + 4u])
			scatter_row(o, y);
		return;
	}
	uint i = it;
	vec3 p = spos[i].xyz, nr = snrm[i].xyz;
	float depth = dot(p, pc.d.xyz);
	uint facing = dot(nr, pc.d.xyz) > 0.0 ? 1u : 0u;
	uint64_t key = (uint64_t(depth_key(depth)) << 32) | uint64_t((facing << 31) | i);
	uint o = i * 8u;
	slist[o + 5u] = uint(key);
	slist[o + 6u] = uint(key >> 32);
	if (!box_is_big(o))
		for (uint y = slist[o + 2u]; y <= slist[o + 4u]; y++)
			scatter_row(o, y);
}
