// bake_common.glsl - the buffers and push constants every bake shader shares (one descriptor
// set layout and one pipeline layout for all of pipeline/bake/vulkan/bake_vk.c's pipelines), and the
// helpers more than one stage needs. Layouts mirror pipeline/bake/vulkan/bake_vk.c.
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
	vec4 d;          // direction, w = list texel
	vec4 u;          // texel axis u, w = grid origin u0
	vec4 v;          // texel axis v, w = grid origin v0
	uint w, h, n, slot;    // grid size, items of this dispatch, link slot of the direction
	uint S, P, d0, dcount; // surfels, points, first direction and count of a gather
	uint mode, gx, lights, glob; // stage switch, x groups of the 2D dispatch, light count,
	                             // where the globals sit in start[] (then the scan's block sums)
	float plane_eps, weight, offset, slack; // own-surface skip distance, pass weight, shadow
	                                       // offset, footprint box slack in metres
	uint cap;        // list entry capacity of keys[] and key_tmp[]
	float near_eps;  // crossings nearer than this are rounding at the origin
	uint pad1, pad2;
} pc;

layout(std430, binding = 0) readonly buffer SFoot { uvec4 sfoot[]; }; // per surfel: surface,
                                                               // fp first, fp count, 1 + its
                                                               // coverage mask (0: none)
layout(std430, binding = 1) readonly buffer Fp { vec4 fp[]; };     // footprint records
                                                               // (pipeline/bake/surfel.h): the
                                                               // reference point, open edges
layout(std430, binding = 2) readonly buffer SOrig { vec4 sorig[]; }; // per surfel: its ray
                                                               // origin (the footprint's centroid),
                                                               // w = its box's half extent on a2
layout(std430, binding = 3) buffer Items { uint items[]; };  // big footprint boxes: surfel, row
layout(std430, binding = 4) buffer SPos { vec4 spos[]; };    // footprint box centre, w = its
                                                               // half extent on a1
layout(std430, binding = 5) buffer SNrm { vec4 snrm[]; };    // w = footprint area
layout(std430, binding = 6) buffer SAlb { vec4 salb[]; };    // w = luminance
layout(std430, binding = 7) buffer SEmi { vec4 semi[]; };    // w = sampling-plane axis
layout(std430, binding = 8) buffer EDirect { vec4 edirect[]; };
layout(std430, binding = 9) buffer LOut { vec4 lout[]; };
layout(std430, binding = 10) buffer EGather { vec4 egather[]; };
layout(std430, binding = 11) readonly buffer BvhNodes { uint bvh_nodes[]; }; // 8 per node
layout(std430, binding = 12) readonly buffer BvhTris { float bvh_tris[]; };  // 9 per tri
layout(std430, binding = 13) readonly buffer Lights { float lights[]; };     // 16 per light
layout(std430, binding = 14) readonly buffer Dirs { vec4 dirs[]; };
layout(std430, binding = 15) buffer Start { uint start[]; };   // texel counts, then starts;
                                                               // globals; scan block sums
layout(std430, binding = 16) buffer Cursor { uint cursor[]; };
layout(std430, binding = 17) buffer SurfelList { uint slist[]; }; // 8 per surfel: home texel,
                                                               // box x0 y0 x1 y1, key lo, hi
layout(std430, binding = 18) buffer Keys { uint64_t keys[]; };   // sorted list entries
layout(std430, binding = 19) buffer SLinks { int slinks[]; };
layout(std430, binding = 20) buffer PLinks { int plinks[]; };
layout(std430, binding = 21) readonly buffer Points { vec4 points[]; };
layout(std430, binding = 22) buffer ShAcc { vec4 shacc[]; };   // 4 per point: [coef] RGBA
layout(std430, binding = 23) buffer KeyTmp { uint64_t key_tmp[]; }; // entries as scattered
layout(std430, binding = 24) buffer EntryTexel { uint entry_texel[]; };
layout(std430, binding = 25) buffer Reach { uint treach[]; };   // per texel: float bits of the
                                                               // largest footprint depth extent
layout(std430, binding = 26) readonly buffer Masks { uint masks[]; }; // 8 per coverage mask

// Globals in start[pc.glob ..]: list entry total, and the scan's block sums from pc.glob + 4.
const uint G_TOTAL = 0u, G_REACH = 1u, G_AUX = 4u;

const int LINK_SKY = -1;
const int LINK_BLACK = -2;
const uint IDX_MASK = 0x7fffffffu;
const uint FACING_BIT = 0x80000000u;

// Invocation index of a 64-wide 2D dispatch (pipeline/bake/vulkan/vk.c kp_vk_dispatch).
uint gindex()
{
	return (gl_WorkGroupID.y * pc.gx + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
}

// Monotone map of a float's order onto uint (pipeline/bake/lists.c depth_key).
uint depth_key(float f)
{
	uint b = floatBitsToUint(f);
	return (b & 0x80000000u) != 0u ? ~b : (b | 0x80000000u);
}

// Texel of a projected position, -1 outside the grid (pipeline/bake/lists.c texel_at).
int texel_at(vec3 p)
{
	float fx = floor((dot(p, pc.u.xyz) - pc.u.w) / pc.d.w);
	float fy = floor((dot(p, pc.v.xyz) - pc.v.w) / pc.d.w);
	if (!(fx >= 0.0 && fx < float(pc.w) && fy >= 0.0 && fy < float(pc.h)))
		return -1;
	return int(uint(fy) * pc.w + uint(fx));
}

// Whether the texel box in slist[o + 1 .. 4] is big: its rows are counted and scattered by
// one invocation each (project.comp and scatter.comp mode 1) instead of all by one.
// pipeline/bake/vulkan/bake_vk.c BIG_BOX lists every surfel whose box can be.
const uint BIG_BOX = 4096u;
bool box_is_big(uint o)
{
	return (slist[o + 3u] - slist[o + 1u] + 1u) * (slist[o + 4u] - slist[o + 2u] + 1u) > BIG_BOX;
}

// Sampling-plane axes of a surfel: dom (normal to the plane), a1, a2.
uvec3 surfel_axes(uint i)
{
	uint dom = uint(semi[i].w);
	return uvec3(dom, (dom + 1u) % 3u, (dom + 2u) % 3u);
}

// pipeline/bake/surfel.h kp_fp_crosses: whether the segment q-r crosses the open edge e, a point on
// an edge's line counting on its negative side, in double.
bool fp_crosses(vec4 e, double q1, double q2, double r1, double r2)
{
	double x0 = e.x, y0 = e.y, x1 = e.z, y1 = e.w;
	precise double sq = (x1 - x0) * (q2 - y0) - (y1 - y0) * (q1 - x0);
	precise double sr = (x1 - x0) * (r2 - y0) - (y1 - y0) * (r1 - x0);
	if ((sq > 0.0lf) == (sr > 0.0lf))
		return false;
	precise double s0 = (r1 - q1) * (y0 - q2) - (r2 - q2) * (x0 - q1);
	precise double s1 = (r1 - q1) * (y1 - q2) - (r2 - q2) * (x1 - q1);
	return (s0 > 0.0lf) != (s1 > 0.0lf);
}

// pipeline/bake/surfel.h kp_mask_bit and the mask test of kp_surfel_covers: whether (q1, q2),
// in surfel i's footprint box, falls on an opaque sub-cell of its coverage mask.
bool mask_covers(uint i, double q1, double q2)
{
	const int E = 16; // KP_SURFEL_MASK_EDGE
	double h1 = double(spos[i].w), h2 = double(sorig[i].w);
	int x = h1 > 0.0lf ? int((q1 + h1) * (double(E) / (2.0lf * h1))) : 0;
	int y = h2 > 0.0lf ? int((q2 + h2) * (double(E) / (2.0lf * h2))) : 0;
	x = clamp(x, 0, E - 1);
	y = clamp(y, 0, E - 1);
	uint b = uint(y * E + x);
	return ((masks[(sfoot[i].w - 1u) * 8u + (b >> 5u)] >> (b & 31u)) & 1u) != 0u;
}

// Whether surfel i needs more than its box test: a partial footprint or a coverage mask.
bool bounded(uint i)
{
	return (sfoot[i].z | sfoot[i].w) != 0u;
}

// pipeline/bake/surfel.h kp_surfel_covers past the cell test: whether (q1, q2), relative to the
// cell centre, lies on surfel i's footprint (not in a hole of its mask, and an even number of
// its open edges between it and the reference point).
bool partial_covers(uint i, double q1, double q2)
{
	uvec4 f = sfoot[i];
	if (f.w != 0u && !mask_covers(i, q1, q2))
		return false;
	if (f.z == 0u)
		return true;
	vec4 r = fp[f.y];
	bool odd = false;
	for (uint k = 1u; k < f.z; k++)
		odd = odd != fp_crosses(fp[f.y + k], q1, q2, double(r.x), double(r.y));
	return !odd;
}

// pipeline/bake/lists.c first_hit: the first footprint hit by the ray o + t w, t > pc.near_eps,
// among the list of texel t, walking from k0 by step (w = step * d); self is skipped, and so
// is its surface up to pc.plane_eps ahead (0xffffffff for a point). The walk looks as far
// behind a centre as the largest footprint listed in that texel reaches (treach[t], a max over
// atomics: order-free).
int first_hit(vec3 o, vec3 w, float od, int step, uint t, int k0, uint self, uint self_surface)
{
	float reach = uintBitsToFloat(treach[t]);
	uint b = start[t], e = start[t + 1u];
	int m = k0;
	while (m - step >= int(b) && m - step < int(e)) {
		uint j = uint(keys[m - step]) & IDX_MASK;
		float tc = dot(spos[j].xyz, w) - od;
		if (tc < -reach)
			break;
		m -= step;
	}
	float best_t = 1.0 / 0.0;
	int best = LINK_SKY;
	bool best_faces = false;
	for (; m >= int(b) && m < int(e); m += step) {
		uint j = uint(keys[m]) & IDX_MASK;
		if (j == self)
			continue;
		vec4 pj = spos[j];
		vec3 nj = snrm[j].xyz;
		vec3 dp = pj.xyz - o;
		float tc = dot(dp, w);
		if (tc - reach > best_t)
			break;
		float den = dot(nj, w);
		if (den == 0.0)
			continue; // the ray runs along j's plane
		float th = dot(nj, dp) / den;
		if (!(th > pc.near_eps))
			continue; // behind the origin, or rounding at it
		bool faces = den < 0.0;
		if (th > best_t || (th == best_t && !(faces && !best_faces)))
			continue;
		if (th <= pc.plane_eps && sfoot[j].x == self_surface)
			continue; // the receiver's own surface, a hair off by rounding
		uvec3 ax = surfel_axes(j);
		vec3 q = o + th * w - pj.xyz;
		// the box a few float ulps of its place wider (pipeline/bake/lists.h KP_FOOTPRINT_SLACK)
		float h1 = pj.w, h2 = sorig[j].w;
		float wid = 4.0 * 1.1920928955078125e-07 * max(max(abs(pj.x), abs(pj.y)), abs(pj.z));
		if (abs(q[ax.y]) > h1 + wid || abs(q[ax.z]) > h2 + wid)
			continue; // through j's texel but beside its footprint's box
		if (bounded(j) && !partial_covers(j, clamp(q[ax.y], -h1, h1), clamp(q[ax.z], -h2, h2)))
			continue; // in its cell but off its surface, or in a hole
		best_t = th;
		best_faces = faces;
		best = faces ? int(j) : LINK_BLACK;
	}
	return best;
}

// ---- fog (pipeline/bake/fog.h; bake_vk.c uploads it): the walks' transfer through media ----
// fogbuf[0] = the fog grid's lo.xyz, nominal spacing h; [1] = nodes per axis xyz, media count;
// [2] = the jitter seed (its two 32-bit halves as float bits in x, y); [3] = the node spacing
// per axis xyz (the nodes span the region exactly); [4 + 5m ..] medium m:
// (sigma_t, height, y0, bounded), (albedo rgb, its luminance), world -> box rows 0..2; then
// the nodes' backs (fog.h), 4 a vec4. fsrc: S (fluence / 4 pi, RGBA) per node. pc.pad2 = media
// (0: no fog, the walks as before).
layout(std430, binding = 28) readonly buffer FogBuf { vec4 fogbuf[]; };
layout(std430, binding = 29) readonly buffer FSrc { vec4 fsrc[]; };
const uint FOG_TAPS = 4u; // KP_FOG_TAPS
const uint FOG_MEDIA = 4u; // where the media start in fogbuf

float fog_inf()
{
	return uintBitsToFloat(0x7f800000u);
}

// The part [a, b] of [t0, t1] inside medium m along o + t w; false when none.
bool fog_interval(uint m, vec3 o, vec3 w, float t0, float t1, out float a, out float b)
{
	uint base = FOG_MEDIA + 5u * m;
	a = t0;
	b = t1;
	if (fogbuf[base].w != 0.0) {
		for (uint k = 0u; k < 3u; k++) {
			vec4 r = fogbuf[base + 2u + k];
			float lp = dot(r.xyz, o) + r.w, lw = dot(r.xyz, w);
			if (lw == 0.0) {
				if (!(lp >= -1.0 && lp <= 1.0))
					return false;
				continue;
			}
			float ta = (-1.0 - lp) / lw, tb = (1.0 - lp) / lw;
			a = max(a, min(ta, tb));
			b = min(b, max(ta, tb));
		}
	}
	return a < b;
}

// Medium m's optical depth over [a, b] (a < b; b may be infinite).
float fog_depth(uint m, vec3 o, vec3 w, float a, float b)
{
	vec4 f = fogbuf[FOG_MEDIA + 5u * m];
	if (!(f.x > 0.0))
		return 0.0;
	if (!(f.y > 0.0))
		return isinf(b) ? fog_inf() : f.x * (b - a);
	float k = w.y / f.y;
	if (isinf(b)) // to the sky: finite only upward
		return k > 0.0 ? f.x * exp(-(o.y + a * w.y - f.z) / f.y) / k : fog_inf();
	// from the lower end, so no exponential overflows where the depth is finite (fog.c)
	float len = b - a, ak = abs(k), x = ak * len;
	float ylo = min(o.y + a * w.y, o.y + b * w.y);
	float factor = x < 0.01 ? len * (1.0 - x * (0.5 - x / 6.0)) : (1.0 - exp(-x)) / ak;
	return f.x * exp(-(ylo - f.z) / f.y) * factor;
}

float fog_transmittance(vec3 o, vec3 w, float t0, float t1)
{
	float tau = 0.0;
	for (uint m = 0u; m < pc.pad2; m++) {
		float a, b;
		if (fog_interval(m, o, w, t0, t1, a, b))
			tau += fog_depth(m, o, w, a, b);
	}
	return exp(-tau);
}

// How many of node j's validity rays meet a back face (fog.h kp_fog_nodes.backs), stored as
// -1 - backs where no tap reads the node (kp_fog_nodes.read).
float fog_node_backs(uint j)
{
	uint base = FOG_MEDIA + 5u * pc.pad2;
	float v = fogbuf[base + j / 4u][j % 4u];
	return v >= 0.0 ? v : -1.0 - v;
}

bool fog_node_read(uint j)
{
	uint base = FOG_MEDIA + 5u * pc.pad2;
	return fogbuf[base + j / 4u][j % 4u] >= 0.0;
}

// S at p: trilinear over the cell's nodes with the fewest backs, clamped to the grid; on a
// face, edge or node of the cell that none of them touch, their plain mean (fog.c sample).
vec4 fog_sample(vec3 p)
{
	vec3 lo = fogbuf[0].xyz, dh = fogbuf[3].xyz;
	uvec3 n = uvec3(fogbuf[1].xyz);
	uvec3 i0;
	vec3 fr;
	for (uint k = 0u; k < 3u; k++) {
		float top = float(n[k] - 1u);
		float x = dh[k] > 0.0 ? clamp((p[k] - lo[k]) / dh[k], 0.0, top) : 0.0;
		uint i = uint(x);
		if (n[k] >= 2u && i > n[k] - 2u)
			i = n[k] - 2u;
		i0[k] = i;
		fr[k] = n[k] >= 2u ? x - float(i) : 0.0;
	}
	float wt[8];
	uint node[8];
	bool in_grid[8];
	float fewest = 1e30;
	for (uint c = 0u; c < 8u; c++) {
		uvec3 ic = i0 + uvec3(c & 1u, (c >> 1u) & 1u, (c >> 2u) & 1u);
		wt[c] = 0.0;
		node[c] = 0u;
		in_grid[c] = !(ic.x >= n.x || ic.y >= n.y || ic.z >= n.z);
		if (!in_grid[c])
			continue;
		wt[c] = ((c & 1u) != 0u ? fr.x : 1.0 - fr.x) * ((c & 2u) != 0u ? fr.y : 1.0 - fr.y) *
			((c & 4u) != 0u ? fr.z : 1.0 - fr.z);
		node[c] = (ic.z * n.y + ic.y) * n.x + ic.x;
		fewest = min(fewest, fog_node_backs(node[c]));
		if (!(wt[c] > 0.0))
			wt[c] = 0.0;
	}
	vec4 s = vec4(0.0), mean = vec4(0.0);
	float wsum = 0.0, count = 0.0;
	for (uint c = 0u; c < 8u; c++) {
		if (!in_grid[c] || fog_node_backs(node[c]) != fewest)
			continue;
		s += wt[c] * fsrc[node[c]];
		mean += fsrc[node[c]];
		wsum += wt[c];
		count += 1.0;
	}
	return wsum > 0.0 ? s / wsum : count > 0.0 ? mean / count : vec4(0.0);
}

// Where o + t w leaves the grid's box (0 when it never is inside it ahead).
float fog_grid_exit(vec3 o, vec3 w)
{
	vec3 lo = fogbuf[0].xyz;
	vec3 hi = lo + (fogbuf[1].xyz - 1.0) * fogbuf[3].xyz;
	float a = 0.0, b = fog_inf();
	for (uint k = 0u; k < 3u; k++) {
		if (w[k] == 0.0) {
			if (!(o[k] >= lo[k] && o[k] <= hi[k]))
				return 0.0;
			continue;
		}
		float ta = (lo[k] - o[k]) / w[k], tb = (hi[k] - o[k]) / w[k];
		a = max(a, min(ta, tb));
		b = min(b, max(ta, tb));
	}
	return a < b ? b : 0.0;
}

// One piece [a, b] of a segment (fog.c piece).
void fog_piece(vec3 o, vec3 w, float a, float b, float tap, inout float T, inout vec4 acc)
{
	float tau = 0.0;
	vec4 at = vec4(0.0), inf_alb = vec4(0.0);
	bool infinite = false;
	for (uint m = 0u; m < pc.pad2; m++) {
		float ma, mb;
		if (!fog_interval(m, o, w, a, b, ma, mb))
			continue;
		float d = fog_depth(m, o, w, ma, mb);
		if (!(d > 0.0))
			continue;
		vec4 al = fogbuf[FOG_MEDIA + 5u * m + 1u];
		if (isinf(d)) {
			if (!infinite)
				inf_alb = al;
			infinite = true;
			continue;
		}
		tau += d;
		at += al * d;
	}
	if (!infinite && !(tau > 0.0))
		return;
	float Tn = infinite ? 0.0 : T * exp(-tau), gone = T - Tn;
	if (gone > 0.0)
		acc += (infinite ? inf_alb : at / tau) * gone * fog_sample(o + tap * w);
	T = Tn;
}

// What a segment from o along w of length len (infinite: to the sky) brings: T end + the
// in-scatter (fog.c kp_fog_segment).
vec4 fog_segment(vec3 o, vec3 w, float len, float u, vec4 end)
{
	float len0 = max(len, 0.0);
	float cap = min(len0, fog_grid_exit(o, w));
	float T = 1.0;
	vec4 acc = vec4(0.0);
	uint K = 0u;
	if (cap > 0.0)
		K = uint(clamp(ceil(cap / fogbuf[0].w), 1.0, float(FOG_TAPS)));
	for (uint k = 0u; k < K; k++) {
		float a = cap * float(k) / float(K), b = cap * float(k + 1u) / float(K);
		fog_piece(o, w, a, b, a + u * (b - a), T, acc);
	}
	if (cap < len0)
		fog_piece(o, w, cap, len0, isinf(len0) ? cap : cap + u * (len0 - cap), T, acc);
	return T * end + acc;
}

// fog.c kp_fog_jitter: the same 64-bit hash, so the same taps as the CPU's (to float).
float fog_jitter(uint64_t i, uint d)
{
	uint64_t seed = (uint64_t(floatBitsToUint(fogbuf[2].y)) << 32) | uint64_t(floatBitsToUint(fogbuf[2].x));
	uint64_t x = seed ^ (i * 0x9E3779B97F4A7C15ul) ^ (uint64_t(d) * 0xD1B54A32D192ED03ul);
	x ^= x >> 30;
	x *= 0xBF58476D1CE4E5B9ul;
	x ^= x >> 27;
	x *= 0x94D049BB133111EBul;
	x ^= x >> 31;
	return float(double(x >> 11) * 1.1102230246251565e-16lf);
}

// What link v brings to a receiver at o looking along w through the fog (bake_cpu.c fog_link).
vec4 fog_link(int v, vec3 o, vec3 w, float u)
{
	if (v == LINK_BLACK)
		return vec4(0.0);
	float len = fog_inf();
	vec4 end = vec4(0.0, 0.0, 0.0, 1.0);
	if (v >= 0) {
		vec3 c = spos[v].xyz, n = snrm[v].xyz, dc = c - o;
		float dn = dot(n, w);
		len = abs(dn) > 1e-3 ? dot(dc, n) / dn : dot(dc, w);
		if (!(len > 0.0))
			len = 0.0;
		end = lout[v];
	}
	return fog_segment(o, w, len, u, end);
}
