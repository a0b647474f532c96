// bake_common.glsl - the buffers and push constants every bake shader shares (one descriptor
// set layout and one pipeline layout for all of pipeline/bake_vk.c's pipelines), and the
// helpers more than one stage needs. Layouts mirror pipeline/bake_vk.c.
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
	vec4 d;          // direction, w = list texel (surfel_raster: xyz = region lo)
	vec4 u;          // texel axis u, w = grid origin u0 (surfel_raster: xyz = region hi)
	vec4 v;          // texel axis v, w = grid origin v0
	uint w, h, n, slot;    // grid size, items of this dispatch, link slot of the direction
	uint S, P, d0, dcount; // surfels, points, first direction and count of a gather
	uint mode, gx, lights, glob; // stage switch, x groups of the 2D dispatch, light count,
	                             // where the globals sit in start[] (then the scan's block sums)
	float plane_eps, weight, offset, slack; // eps, pass weight, shadow offset (raster: half
	                                       // spacing), footprint box slack in metres
	uint cap, pad0, pad1, pad2;  // list entry capacity of keys[] and key_tmp[]
} pc;

layout(std430, binding = 0) readonly buffer TriI { int64_t tri_i[]; };  // 16 per triangle
layout(std430, binding = 1) readonly buffer TriF { float tri_f[]; };    // 32 per triangle
layout(std430, binding = 2) readonly buffer Mats { uint mats[]; };      // 16 per material
layout(std430, binding = 3) readonly buffer Texels { uint texels[]; };  // sRGB LUT, RGBA8
layout(std430, binding = 4) buffer Items { uint items[]; };  // raster items, 6 uints each
layout(std430, binding = 5) buffer SPos { vec4 spos[]; };    // w = footprint half size
layout(std430, binding = 6) buffer SNrm { vec4 snrm[]; };
layout(std430, binding = 7) buffer SAlb { vec4 salb[]; };    // w = luminance
layout(std430, binding = 8) buffer SEmi { vec4 semi[]; };    // w = sampling-plane axis
layout(std430, binding = 9) buffer EDirect { vec4 edirect[]; };
layout(std430, binding = 10) buffer LOut { vec4 lout[]; };
layout(std430, binding = 11) buffer EGather { vec4 egather[]; };
layout(std430, binding = 12) readonly buffer BvhNodes { uint bvh_nodes[]; }; // 8 per node
layout(std430, binding = 13) readonly buffer BvhTris { float bvh_tris[]; };  // 9 per tri
layout(std430, binding = 14) readonly buffer Lights { float lights[]; };     // 16 per light
layout(std430, binding = 15) readonly buffer Dirs { vec4 dirs[]; };
layout(std430, binding = 16) buffer Start { uint start[]; };   // texel counts, then starts;
                                                               // globals; scan block sums
layout(std430, binding = 17) buffer Cursor { uint cursor[]; };
layout(std430, binding = 18) buffer SurfelList { uint slist[]; }; // 8 per surfel: home texel,
                                                               // box x0 y0 x1 y1, key lo, hi
layout(std430, binding = 19) buffer Keys { uint64_t keys[]; };   // sorted list entries
layout(std430, binding = 20) buffer SLinks { int slinks[]; };
layout(std430, binding = 21) buffer PLinks { int plinks[]; };
layout(std430, binding = 22) readonly buffer Points { vec4 points[]; };
layout(std430, binding = 23) buffer ShAcc { vec4 shacc[]; };   // 4 per point: [coef] RGBA
layout(std430, binding = 24) buffer KeyTmp { uint64_t key_tmp[]; }; // entries as scattered
layout(std430, binding = 25) buffer EntryTexel { uint entry_texel[]; };
layout(std430, binding = 26) buffer Reach { uint treach[]; };   // per texel: float bits of the
                                                               // largest footprint depth extent
layout(std430, binding = 27) buffer SCorner { vec4 scorner[]; }; // 2 per surfel: a centroid
                                                               // or edge surfel's triangle
                                                               // corners (a1, a2) x 3 relative
                                                               // to spos, then 1 (centroid),
                                                               // 2 (edge) or 0 (a square)

// Triangle records: REC_I int64 in tri_i, REC_F floats in tri_f (positions first).
const uint REC_I = 24u, REC_F = 52u; // pipeline/bake_vk.c

// Globals in start[pc.glob ..]: list entry total, and the scan's block sums from pc.glob + 4.
const uint G_TOTAL = 0u, G_REACH = 1u, G_AUX = 4u;

const int LINK_SKY = -1;
const int LINK_BLACK = -2;
const uint IDX_MASK = 0x7fffffffu;
const uint FACING_BIT = 0x80000000u;

// Invocation index of a 64-wide 2D dispatch (pipeline/vk.c kp_vk_dispatch).
uint gindex()
{
	return (gl_WorkGroupID.y * pc.gx + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
}

// Monotone map of a float's order onto uint (pipeline/lists.c depth_key).
uint depth_key(float f)
{
	uint b = floatBitsToUint(f);
	return (b & 0x80000000u) != 0u ? ~b : (b | 0x80000000u);
}

// Texel of a projected position, -1 outside the grid (pipeline/lists.c texel_at).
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
// pipeline/bake_vk.c BIG_BOX lists every surfel whose box can be.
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

// Whether surfel i's footprint is its triangle (a centroid surfel, pipeline/surfel.c).
bool is_tri(uint i)
{
	return scorner[i * 2u + 1u].z == 1.0;
}

// Whether surfel i is an edge surfel (pipeline/surfel.h KP_SURFEL_EDGE).
bool is_edge(uint i)
{
	return scorner[i * 2u + 1u].z == 2.0;
}

// pipeline/lists.c in_tri: whether (q1, q2) lies in surfel i's triangle grown by 1e-5 of
// twice its area (so rays along an edge two triangles share hit one of them), in double.
bool in_tri_tol(uint i, float q1f, float q2f, double rel)
{
	vec4 c01 = scorner[i * 2u], c2 = scorner[i * 2u + 1u];
	double x0 = c01.x, y0 = c01.y, x1 = c01.z, y1 = c01.w, x2 = c2.x, y2 = c2.y;
	double q1 = q1f, q2 = q2f;
	precise double a = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0);
	precise double e0 = (x1 - x0) * (q2 - y0) - (y1 - y0) * (q1 - x0);
	precise double e1 = (x2 - x1) * (q2 - y1) - (y2 - y1) * (q1 - x1);
	precise double e2 = (x0 - x2) * (q2 - y2) - (y0 - y2) * (q1 - x2);
	if (a < 0.0lf) {
		a = -a;
		e0 = -e0;
		e1 = -e1;
		e2 = -e2;
	}
	double tol = rel * a;
	return e0 >= tol && e1 >= tol && e2 >= tol;
}

bool in_tri(uint i, float q1f, float q2f)
{
	return in_tri_tol(i, q1f, q2f, -1e-5lf);
}

// pipeline/lists.c edge_covers: the triangle's part of an edge surfel's own cell and (within
// its grown square, half hh) of each neighbour cell whose centre is outside the triangle
// shrunk by a hair.
bool edge_covers(uint i, float hh, float q1, float q2)
{
	if (!in_tri(i, q1, q2))
		return false;
	float h0 = 0.5 * hh;
	if (abs(q1) <= h0 && abs(q2) <= h0)
		return true;
	float s1 = q1 > h0 ? hh : q1 < -h0 ? -hh : 0.0, s2 = q2 > h0 ? hh : q2 < -h0 ? -hh : 0.0;
	return !in_tri_tol(i, s1, s2, 1e-5lf);
}

// pipeline/lists.c first_hit: the first footprint hit by the ray o + t w, t > eps, among
// the list of texel t, walking from k0 by step (w = step * d); self is skipped. The walk
// looks as far behind a centre as the largest footprint listed in that texel reaches
// (treach[t], a max over atomics: order-free).
int first_hit(vec3 o, vec3 w, float od, int step, uint t, int k0, uint self, float eps)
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
		if (!(th > eps))
			continue; // behind the origin, or the receiver's own surface
		bool faces = den < 0.0;
		if (th > best_t || (th == best_t && !(faces && !best_faces)))
			continue;
		uvec3 ax = surfel_axes(j);
		vec3 q = o + th * w - pj.xyz;
		if (abs(q[ax.y]) > pj.w || abs(q[ax.z]) > pj.w)
			continue; // through j's texel but beside its footprint
		if (is_tri(j) && !in_tri(j, q[ax.y], q[ax.z]))
			continue; // beside its triangle
		if (is_edge(j) && !edge_covers(j, pj.w, q[ax.y], q[ax.z]))
			continue; // in a neighbour cell with its own surfel, or off the triangle
		best_t = th;
		best_faces = faces;
		best = faces ? int(j) : LINK_BLACK;
	}
	return best;
}
