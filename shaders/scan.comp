#version 450
// scan.comp - exclusive prefix sum of the texel counts start[0 .. n) in place (start[n] =
// the total) and a copy into cursor, in three dispatches so no invocation loops long
// (lavapipe caps an invocation at 65535 loop iterations):
//  mode 0: workgroup g scans its block of 1024 counts (16 per invocation), block total to
//          the block sums at start[glob + G_AUX + g];
//  mode 1: one workgroup scans the block sums;
//  mode 2: every count adds its block's offset; cursor gets the result.
// Integer work, so deterministic.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

shared uint partial[64];

void scan_shared(uint lid)
{
	barrier();
	if (lid == 0u) {
		uint run = 0u;
		for (uint k = 0u; k < 64u; k++) {
			uint x = partial[k];
			partial[k] = run;
			run += x;
		}
	}
	barrier();
}

void main()
{
	uint lid = gl_LocalInvocationID.x, n = pc.n, aux = pc.glob + G_AUX;
	uint g = gl_WorkGroupID.y * pc.gx + gl_WorkGroupID.x;
	if (pc.mode == 0u) {
		if (g >= (n + 1023u) / 1024u)
			return; // a whole workgroup past the last block (uniform: barriers stay safe)
		uint b = min(g * 1024u + lid * 16u, n), e = min(b + 16u, n);
		uint sum = 0u;
		for (uint t = b; t < e; t++)
			sum += start[t];
		partial[lid] = sum;
		scan_shared(lid);
		uint run = partial[lid];
		for (uint t = b; t < e; t++) {
			uint x = start[t];
			start[t] = run;
			run += x;
		}
		if (lid == 63u)
			start[aux + g] = run; // local exclusive starts end at the block total
	} else if (pc.mode == 1u) {
		uint blocks = (n + 1023u) / 1024u;
		uint chunk = (blocks + 63u) / 64u;
		uint b = min(lid * chunk, blocks), e = min(b + chunk, blocks);
		uint sum = 0u;
		for (uint k = b; k < e; k++)
			sum += start[aux + k];
		partial[lid] = sum;
		scan_shared(lid);
		uint run = partial[lid];
		for (uint k = b; k < e; k++) {
			uint x = start[aux + k];
			start[aux + k] = run;
			run += x;
		}
		if (lid == 63u)
			start[n] = run;
	} else {
		uint t = gindex();
		if (t >= n)
			return;
		uint s = start[t] + start[aux + t / 1024u];
		start[t] = s;
		cursor[t] = s;
	}
}
