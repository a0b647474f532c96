#version 450
// sort.comp - list build step 4: every entry's rank within its texel's run (how many keys of
// the run are smaller) is its sorted position. Keys are distinct within a run (they end in
// the surfel index and a surfel enters a texel once), so the ranks are a permutation and
// the order is total. One invocation per entry, a loop as long as its list: bounded work
// per invocation (lavapipe caps loops at 65535 iterations, which a per-list insertion sort
// of a long edge-on list would exceed) and parallel where the seed's bubble sort was serial.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint k = gindex();
	if (k >= pc.n || k >= start[pc.glob + G_TOTAL])
		return;
	uint t = entry_texel[k];
	uint b = start[t], e = start[t + 1u];
	uint64_t x = key_tmp[k];
	uint rank = 0u;
	for (uint m = b; m < e; m++)
		rank += key_tmp[m] < x ? 1u : 0u;
	keys[b + rank] = x;
}
