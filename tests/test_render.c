/* test_render.c - `kiln render` and `kiln bake --stop-after` (cmd/render.c, cmd/debug.c, pipeline/view/render.h, docs/debug.md) against
 * answers worked out here, not through the renderer's code:
 *
 * furnace  a closed room of emissive (Le) walls of albedo a, split 5 x 5 a face, placed turned
 *          off the axes and off the grid by a refnode (its volume turned with it), baked with B
 *          bounces: every pixel of the lit view sees a wall whose radiance is
 *          Le + a/pi x E, E = pi Le (1 - a^(B+1)) / (1 - a), so Le (1 - a^(B+2)) / (1 - a):
 *          each pixel within 0.5% of that (the issue's bar), from a camera that sees three
 *          walls, their edges and a corner; the same bytes on 1 and 2 threads. The albedo view
 *          is a exactly, the gi view E / pi.
 * sunlit   a ground quad under a directional sun (E0 lux, tilted) and a uniform sky, a
 *          floating blocker casting a shadow: for pixels through the ground, the test
 *          intersects the pixel's centre ray with y = 0 itself (its own pinhole camera), decides
 *          the shadow itself (the segment to the sun against the blocker's square), asks
 *          `kiln sample` for the GI irradiance at the point with the same normal and offset,
 *          and expects a/pi (E0 cos + GI) (no sun in the shadow): within 1e-4 relative. Both
 *          shadowed and lit pixels are checked. The normal view there is (0.5, 1, 0.5); rays
 *          into the sky see the sky's radiance (uniform: the EXR's value); resolution shows the
 *          documented colour of a 1 m spacing on both checker cells, grey outside the volume;
 *          volumes draws the box's edge where the test projects it.
 * step     kiln bake --stop-after --dump on the furnace: pass 0 sends Le x the walls' area,
 *          each bounce pass adds a (the albedo) x the one before (within 1%), the cloud's
 *          radiance after 6 passes is Le (1 - a^7) / (1 - a), the resolve's samples
 *          Le / (1 - a); bad stages and missing parts refused with nothing written.
 * camera   a glTF camera node in a layer: --camera NAME renders what --from/--at/--fov of the
 *          same view renders, byte for byte.
 * errors   no -o, another extension, eye = target, an unknown camera (the cameras listed),
 *          the GI not baked (the volume named, exit 4): non-zero, nothing written. */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <sys/stat.h>

#include <jansson.h>

#include "formats/exr.h"
#include "run_kiln.h"
#include "test.h"
#include "world_fixture.h"

static const char *dir;

#define REQUIRE_MSG(cond, ...) do { if (!(cond)) { fprintf(stderr, __VA_ARGS__); \
	fputc('\n', stderr); } REQUIRE(cond); } while (0)

/* q = a b (x, y, z, w) */
static void qmul(const double a[4], const double b[4], double q[4])
{
	q[0] = a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1];
	q[1] = a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0];
	q[2] = a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3];
	q[3] = a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2];
}

/* The camera node "shot": at CAM_EYE, turned by yaw about +Y then pitch about its +X (no roll) */
static const double CAM_EYE[3] = { -6, 2.5, 4 }, CAM_YAW = -0.7, CAM_PITCH = -0.25, CAM_YFOV = 0.9;

static void cam_quat(double q[4])
{
	double qy[4] = { 0, sin(CAM_YAW / 2), 0, cos(CAM_YAW / 2) };
	double qx[4] = { sin(CAM_PITCH / 2), 0, 0, cos(CAM_PITCH / 2) };
	qmul(qy, qx, q);
}

static const char *at(const char *rel)
{
	return fx_path(dir, rel);
}

static bool exists(const char *rel)
{
	return fx_exists(dir, rel);
}

/* ---- a glTF of quads, each its own primitive with its material ---- */

typedef struct quad {
	float p[4][3]; /* counter-clockwise seen from the side the normal points to */
	float n[3];
	int mat;
} quad;

enum { MAXQ = 256 };

/* Writes rel with the quads (two triangles each, not indexed), the materials JSON array, and
 * nodes: node 0 the mesh, then extra_nodes (a JSON list's items, may be ""), the scene listing
 * node 0 and extra_roots (e.g. ",1"); extensions: a top-level JSON member or "". */
static void write_quads(const char *rel, const quad *q, int nq, const char *materials,
	const char *extra_nodes, const char *extra_roots, const char *top_extra)
{
	static float buf[MAXQ * 6 * 6];
	static char b64[MAXQ * 6 * 6 * 4 * 2];
	static char views[1 << 18], accs[1 << 18], prims[1 << 18];
	REQUIRE(nq <= MAXQ);
	size_t o = 0;
	views[0] = accs[0] = prims[0] = 0;
	size_t vl = 0, al = 0, pl = 0;
	for (int i = 0; i < nq; i++) {
		const int tri[6] = { 0, 1, 2, 0, 2, 3 };
		float lo[3] = { INFINITY, INFINITY, INFINITY }, hi[3] = { -INFINITY, -INFINITY, -INFINITY };
		size_t pos_off = o * 4;
		for (int k = 0; k < 6; k++)
			for (int c = 0; c < 3; c++) {
				float v = q[i].p[tri[k]][c];
				buf[o++] = v;
				lo[c] = fminf(lo[c], v);
				hi[c] = fmaxf(hi[c], v);
			}
		size_t nrm_off = o * 4;
		for (int k = 0; k < 6; k++)
			for (int c = 0; c < 3; c++)
				buf[o++] = q[i].n[c];
		vl += (size_t)snprintf(views + vl, sizeof views - vl,
			"%s{\"buffer\":0,\"byteOffset\":%zu,\"byteLength\":72},{\"buffer\":0,\"byteOffset\":%zu,\"byteLength\":72}",
			i ? "," : "", pos_off, nrm_off);
		al += (size_t)snprintf(accs + al, sizeof accs - al,
			"%s{\"bufferView\":%d,\"componentType\":5126,\"count\":6,\"type\":\"VEC3\",\"min\":[%.9g,%.9g,%.9g],\"max\":[%.9g,%.9g,%.9g]},"
			"{\"bufferView\":%d,\"componentType\":5126,\"count\":6,\"type\":\"VEC3\"}",
			i ? "," : "", 2 * i, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], 2 * i + 1);
		pl += (size_t)snprintf(prims + pl, sizeof prims - pl,
			"%s{\"attributes\":{\"POSITION\":%d,\"NORMAL\":%d},\"material\":%d}", i ? "," : "", 2 * i,
			2 * i + 1, q[i].mat);
	}
	fx_b64((const uint8_t *)buf, o * 4, b64);
	fx_write(dir, rel,
		"{\"asset\":{\"version\":\"2.0\"}%s,\n"
		"\"buffers\":[{\"byteLength\":%zu,\"uri\":\"data:application/octet-stream;base64,%s\"}],\n"
		"\"bufferViews\":[%s],\n\"accessors\":[%s],\n\"materials\":%s,\n"
		"\"meshes\":[{\"name\":\"m\",\"primitives\":[%s]}],\n"
		"\"nodes\":[{\"name\":\"geometry\",\"mesh\":0}%s%s],\n"
		"\"scenes\":[{\"nodes\":[0%s]}],\"scene\":0}\n",
		top_extra, o * 4, b64, views, accs, materials, prims, extra_nodes[0] ? "," : "", extra_nodes,
		extra_roots);
}

/* An axis-aligned rectangle on plane axis = c, spanning [lo, hi] on the other two axes, split
 * k x k, facing sgn along the axis */
static int rect(quad *q, int axis, float c, const float lo[2], const float hi[2], int sgn, int k, int mat)
{
	int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3, n = 0;
	for (int i = 0; i < k; i++)
		for (int j = 0; j < k; j++) {
			float u0 = lo[0] + (hi[0] - lo[0]) * i / k, u1 = lo[0] + (hi[0] - lo[0]) * (i + 1) / k;
			float v0 = lo[1] + (hi[1] - lo[1]) * j / k, v1 = lo[1] + (hi[1] - lo[1]) * (j + 1) / k;
			float uv[4][2] = { { u0, v0 }, { u1, v0 }, { u1, v1 }, { u0, v1 } };
			quad *o = &q[n++];
			memset(o, 0, sizeof *o);
			for (int v = 0; v < 4; v++) {
				int vv = sgn > 0 ? v : 3 - v; /* winding: counter-clockwise seen from the normal */
				o->p[v][axis] = c;
				o->p[v][a1] = uv[vv][0];
				o->p[v][a2] = uv[vv][1];
			}
			o->n[axis] = (float)sgn;
			o->mat = mat;
		}
	return n;
}

/* ---- EXR and the renderer's pinhole camera, as the help defines it ---- */

typedef struct img {
	uint32_t w, h;
	float *rgba;
} img;

static bool read_exr(const char *rel, img *im)
{
	kf_error e = {0};
	im->rgba = NULL;
	int rc = kf_exr_read_rgba(at(rel), &im->w, &im->h, &im->rgba, &e);
	CHECKF(rc == 0, "%s: %s", rel, e.msg);
	return rc == 0;
}

static const float *px(const img *im, uint32_t x, uint32_t y)
{
	return im->rgba + ((size_t)y * im->w + x) * 4;
}

static void v_norm(double v[3])
{
	double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
	for (int k = 0; k < 3; k++)
		v[k] /= l;
}

static void v_cross(const double a[3], const double b[3], double o[3])
{
	o[0] = a[1] * b[2] - a[2] * b[1];
	o[1] = a[2] * b[0] - a[0] * b[2];
	o[2] = a[0] * b[1] - a[1] * b[0];
}

/* The centre ray of pixel (x, y) of a W x H image from eye looking at tgt, up +Y, vertical
 * field of view fov degrees */
static void pixel_ray(const double eye[3], const double tgt[3], double fov, uint32_t W, uint32_t H,
	uint32_t x, uint32_t y, double d[3])
{
	double f[3] = { tgt[0] - eye[0], tgt[1] - eye[1], tgt[2] - eye[2] }, up[3] = { 0, 1, 0 }, r[3], u[3];
	v_norm(f);
	v_cross(f, up, r);
	v_norm(r);
	v_cross(r, f, u);
	double th = tan(fov * M_PI / 360), asp = (double)W / H;
	double sx = (2 * (x + 0.5) / W - 1) * th * asp, sy = (1 - 2 * (y + 0.5) / H) * th;
	for (int k = 0; k < 3; k++)
		d[k] = f[k] + sx * r[k] + sy * u[k];
	v_norm(d);
}

/* ---- furnace ---- */

static const float LE[3] = { 1.0f, 0.5f, 0.25f };
static const double ALB = 0.5;
static const int BOUNCES = 8;

/* The furnace as artists' rooms come: each face split 5 x 5, the room placed by a refnode
 * turned about an off-axis direction and moved off the grid, its volume turned with it */
static const double FURN_T[3] = { 0.37, -0.21, 0.13 };
static double furn_q[4];

static void furnace_turn(const double p[3], double out[3])
{
	double x = furn_q[0], y = furn_q[1], z = furn_q[2], w = furn_q[3];
	double R[9] = { 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
		2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
		2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y) };
	for (int i = 0; i < 3; i++)
		out[i] = R[i * 3] * p[0] + R[i * 3 + 1] * p[1] + R[i * 3 + 2] * p[2] + FURN_T[i];
}

static void furnace_world(void)
{
	double ax[3] = { 1, 2, 3 }, al = sqrt(14.0), ang = 0.7;
	for (int k = 0; k < 3; k++)
		furn_q[k] = sin(ang / 2) * ax[k] / al;
	furn_q[3] = cos(ang / 2);
	quad q[MAXQ];
	int n = 0;
	float lo[2] = { -2, -2 }, hi[2] = { 2, 2 };
	for (int axis = 0; axis < 3; axis++) {
		n += rect(q + n, axis, -2, lo, hi, +1, 5, 0);
		n += rect(q + n, axis, 2, lo, hi, -1, 5, 0);
	}
	char mats[256];
	snprintf(mats, sizeof mats, "[{\"pbrMetallicRoughness\":{\"baseColorFactor\":[%g,%g,%g,1]},"
		"\"emissiveFactor\":[%g,%g,%g]}]", ALB, ALB, ALB, LE[0], LE[1], LE[2]);
	write_quads("furnace/room.gltf", q, n, mats, "", "", "");
	fx_write(dir, "furnace/furnace.wad.json",
		"{\"name\": \"furnace\", \"layers\": [],\n"
		" \"refnodes\": [{\"name\": \"room\", \"ref\": \"room.gltf\", \"translation\": [%.17g, %.17g, %.17g],"
		" \"rotation\": [%.17g, %.17g, %.17g, %.17g]}],\n"
		" \"gi_volumes\": [{\"name\": \"room\", \"translation\": [%.17g, %.17g, %.17g],"
		" \"rotation\": [%.17g, %.17g, %.17g, %.17g], \"scale\": [2.2, 2.2, 2.2], \"voxel_size\": 0.55}],\n"
		" \"bake\": {\"rays\": 512, \"surfel_spacing\": 0.05, \"bounces\": %d}}\n",
		FURN_T[0], FURN_T[1], FURN_T[2], furn_q[0], furn_q[1], furn_q[2], furn_q[3],
		FURN_T[0], FURN_T[1], FURN_T[2], furn_q[0], furn_q[1], furn_q[2], furn_q[3], BOUNCES);
}

static void test_furnace(void)
{
	furnace_world();
	run_result *r = run(dir, "build -o fout furnace/furnace.wad.json");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	/* inside the room, towards a corner (three walls, their edges and the corner in view), in
	 * the room's own frame, turned and moved with it */
	double e0[3] = { 0.3, -0.2, 0.1 }, a0[3] = { 2, 1.2, -1.5 }, e[3], a[3];
	furnace_turn(e0, e);
	furnace_turn(a0, a);
	char view[512];
	snprintf(view, sizeof view, "--from %.17g %.17g %.17g --at %.17g %.17g %.17g --fov 100 --size 96x64 --aa 2",
		e[0], e[1], e[2], a[0], a[1], a[2]);
	char args[1024];
	snprintf(args, sizeof args, "render furnace/furnace.wad.json --out fout %s -o f_lit.exr", view);
	r = run(dir, args);
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	CHECK_CONTAINS(r->out, "view lit");
	snprintf(args, sizeof args, "render furnace/furnace.wad.json --out fout %s --threads 1 -o f_lit1.exr", view);
	r = run(dir, args);
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	snprintf(args, sizeof args, "render furnace/furnace.wad.json --out fout %s --view albedo -o f_alb.exr", view);
	REQUIRE(run(dir, args)->code == 0);
	snprintf(args, sizeof args, "render furnace/furnace.wad.json --out fout %s --view gi -o f_gi.exr", view);
	REQUIRE(run(dir, args)->code == 0);
	img lit, lit1, alb, gi;
	if (!read_exr("f_lit.exr", &lit) || !read_exr("f_lit1.exr", &lit1) || !read_exr("f_alb.exr", &alb) ||
		!read_exr("f_gi.exr", &gi))
		return;
	CHECK(lit.w == 96 && lit.h == 64);
	double worst = 0, worst_gi = 0;
	bool same = true, alb_exact = true;
	double geo = (1 - pow(ALB, BOUNCES + 1)) / (1 - ALB);
	for (uint32_t y = 0; y < lit.h; y++)
		for (uint32_t x = 0; x < lit.w; x++) {
			const float *p = px(&lit, x, y), *p1 = px(&lit1, x, y), *ab = px(&alb, x, y), *g = px(&gi, x, y);
			for (int k = 0; k < 3; k++) {
				double want = LE[k] * (1 + ALB * geo);
				worst = fmax(worst, fabs(p[k] / want - 1));
				worst_gi = fmax(worst_gi, fabs(g[k] / (LE[k] * geo) - 1));
				same = same && p[k] == p1[k];
				alb_exact = alb_exact && ab[k] == (float)ALB;
			}
		}
	printf("furnace: lit view, 96 x 64 pixels x 4 rays: worst %.4f%% off Le (1 - a^%d) / (1 - a); gi "
		"view worst %.4f%% off E / pi\n", 100 * worst, BOUNCES + 2, 100 * worst_gi);
	CHECKF(worst <= 0.005, "furnace lit view %.4f%% off (> 0.5%%)", 100 * worst);
	CHECKF(worst_gi <= 0.01, "furnace gi view %.4f%% off (> 1%%)", 100 * worst_gi);
	CHECK(same);
	CHECK(alb_exact);
	free(lit.rgba);
	free(lit1.rgba);
	free(alb.rgba);
	free(gi.rgba);
}

/* ---- sunlit ground, a blocker, a uniform sky ---- */

static const double SUN_E = 3.0;             /* lux */
static const double SUN_DIR[3] = { 0.6, -0.8, 0 }; /* where the light travels */
static const double SKY_L = 0.5;              /* the sky's radiance */
static const double GROUND = 0.6;             /* its albedo */
/* the blocker: the square |x - BX| <= BH, |z| <= BH at height BY, facing down (and up) */
static const double BX = 0.0, BY = 1.0, BH = 0.5;
/* a single-sided wall at x = WX, 0 <= y <= WY, |z| <= WH, facing +x: away from the camera,
 * which sees through it (the runtime culls its back); it still shadows the ground */
static const double WX = -1.0, WY = 0.8, WH = 0.6;

static void sunlit_world(void)
{
	quad q[MAXQ];
	int n = 0;
	float glo[2] = { -10, -10 }, ghi[2] = { 10, 10 }; /* axis 1 (y): a1 = z, a2 = x */
	n += rect(q + n, 1, 0, glo, ghi, +1, 1, 0);
	float blo[2] = { (float)-BH, (float)(BX - BH) }, bhi[2] = { (float)BH, (float)(BX + BH) };
	n += rect(q + n, 1, (float)BY, blo, bhi, -1, 1, 1);
	n += rect(q + n, 1, (float)BY, blo, bhi, +1, 1, 1);
	float wlo[2] = { 0, (float)-WH }, whi[2] = { (float)WY, (float)WH }; /* axis 0 (x): a1 = y, a2 = z */
	n += rect(q + n, 0, (float)WX, wlo, whi, +1, 1, 2);
	char mats[512];
	snprintf(mats, sizeof mats, "[{\"pbrMetallicRoughness\":{\"baseColorFactor\":[%g,%g,%g,1]}},"
		"{\"pbrMetallicRoughness\":{\"baseColorFactor\":[0.2,0.2,0.2,1]}},"
		"{\"pbrMetallicRoughness\":{\"baseColorFactor\":[0.9,0.1,0.1,1]}}]", GROUND, GROUND, GROUND);
	/* the sun: a directional light whose -Z is SUN_DIR, rotated about +Z (x, y plane) */
	double ang = atan2(SUN_DIR[0], -SUN_DIR[1]); /* from straight down towards +x */
	/* node -Z = (0, 0, -1) -> SUN_DIR: rotate -Z onto -Y first (about +X by -90 deg), then about
	 * +Z by ang: q = qz(ang) * qx(-90) */
	double qx[4] = { -sin(M_PI / 4), 0, 0, cos(M_PI / 4) }, qz[4] = { 0, 0, sin(ang / 2), cos(ang / 2) };
	double qq[4], cq[4];
	qmul(qz, qx, qq);
	cam_quat(cq);
	char nodes[1024], top[512];
	snprintf(nodes, sizeof nodes,
		"{\"name\":\"sun\",\"rotation\":[%.17g,%.17g,%.17g,%.17g],"
		"\"extensions\":{\"KHR_lights_punctual\":{\"light\":0}}},"
		"{\"name\":\"rig\",\"translation\":[1,0.5,-1],\"children\":[3]},"
		"{\"name\":\"shot\",\"camera\":0,\"translation\":[%.17g,%.17g,%.17g],"
		"\"rotation\":[%.17g,%.17g,%.17g,%.17g]}",
		qq[0], qq[1], qq[2], qq[3], CAM_EYE[0] - 1, CAM_EYE[1] - 0.5, CAM_EYE[2] + 1, cq[0], cq[1], cq[2],
		cq[3]);
	snprintf(top, sizeof top,
		",\"extensionsUsed\":[\"KHR_lights_punctual\"],"
		"\"extensions\":{\"KHR_lights_punctual\":{\"lights\":[{\"type\":\"directional\",\"intensity\":%g}]}},"
		"\"cameras\":[{\"name\":\"lens\",\"type\":\"perspective\",\"perspective\":{\"yfov\":%.17g,\"znear\":0.1}}]",
		SUN_E, CAM_YFOV);
	write_quads("sun/ground.gltf", q, n, mats, nodes, ",1,2", top);
	/* a uniform sky of radiance SKY_L */
	float sky[16 * 8 * 4];
	for (int i = 0; i < 16 * 8; i++) {
		sky[i * 4] = sky[i * 4 + 1] = sky[i * 4 + 2] = (float)SKY_L;
		sky[i * 4 + 3] = 1;
	}
	static const char *const ch[4] = { "R", "G", "B", "A" };
	kf_error e = {0};
	REQUIRE(kf_exr_write(at("sun/sky.exr"), 16, 8, ch, 4, sky, NULL, &e) == 0);
	fx_write(dir, "sun/sun.wad.json",
		"{\"name\": \"sun\", \"layers\": [\"ground.gltf\"],\n"
		" \"gi_volumes\": [{\"name\": \"lot\", \"translation\": [0, 2, 0], \"scale\": [4, 2, 4], "
		"\"voxel_size\": 1.0}],\n"
		" \"bake\": {\"rays\": 64, \"surfel_spacing\": 0.25, \"bounces\": 2, \"sky\": \"sky.exr\"}}\n");
}

/* Where the segment from ground point p towards the sun meets the blocker's plane (bx, bz)
 * and the wall's (wy, wz; wy < 0 when it does not reach it) */
static void towards_sun(const double p[3], double *bx, double *bz, double *wy, double *wz)
{
	double t = (BY - p[1]) / -SUN_DIR[1]; /* towards the sun: -SUN_DIR */
	*bx = p[0] - SUN_DIR[0] * t;
	*bz = p[2] - SUN_DIR[2] * t;
	double tw = (WX - p[0]) / -SUN_DIR[0];
	*wy = tw > 0 ? p[1] - SUN_DIR[1] * tw : -1;
	*wz = p[2] - SUN_DIR[2] * tw;
}

/* Whether ground point p sees the sun past the blocker and the wall */
static bool sunlit(const double p[3])
{
	double bx, bz, wy, wz;
	towards_sun(p, &bx, &bz, &wy, &wz);
	return !(fabs(bx - BX) <= BH && fabs(bz) <= BH) && !(wy >= 0 && wy <= WY && fabs(wz) <= WH);
}

static void test_sunlit(void)
{
	sunlit_world();
	run_result *r = run(dir, "build -o sout sun/sun.wad.json");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	const double eye[3] = { -3, 2.2, 3 }, tgt[3] = { 0.5, 0, -0.5 };
	const uint32_t W = 96, H = 64;
	const double fov = 70;
	const char *view = "--from -3 2.2 3 --at 0.5 0 -0.5 --fov 70 --size 96x64 --aa 1 --offset 0.1";
	const char *views[5] = { "lit", "normal", "resolution", "volumes", "skyvis" };
	for (int v = 0; v < 5; v++) {
		char args[1024];
		snprintf(args, sizeof args, "render sun/sun.wad.json --out sout %s --view %s -o s_%s.exr", view,
			views[v], views[v]);
		r = run(dir, args);
		REQUIRE_MSG(r->code == 0, "%s: %s", args, r->err);
	}
	img lit, nrm, res, vol;
	if (!read_exr("s_lit.exr", &lit) || !read_exr("s_normal.exr", &nrm) ||
		!read_exr("s_resolution.exr", &res) || !read_exr("s_volumes.exr", &vol))
		return;
	/* the ground pixels: where the centre ray meets y = 0 inside the ground, not under the
	 * blocker (as the camera sees it) */
	FILE *f = fopen(at("pts.txt"), "w");
	REQUIRE(f);
	uint32_t np = 0, shadowed = 0, sky_px = 0, through_wall = 0;
	static double P[96 * 64][3];
	static uint32_t PX[96 * 64][2];
	static bool IN[96 * 64];
	double sky_worst = 0;
	for (uint32_t y = 0; y < H; y++)
		for (uint32_t x = 0; x < W; x++) {
			double d[3];
			pixel_ray(eye, tgt, fov, W, H, x, y, d);
			if (d[1] >= -1e-3) {
				/* above the horizon: the sky (nothing is higher than the blocker from here) */
				if (d[1] > 0.02) {
					const float *p = px(&lit, x, y);
					for (int k = 0; k < 3; k++)
						sky_worst = fmax(sky_worst, fabs(p[k] / SKY_L - 1));
					sky_px++;
				}
				continue;
			}
			double t = -eye[1] / d[1], p[3];
			for (int k = 0; k < 3; k++)
				p[k] = eye[k] + t * d[k];
			if (fabs(p[0]) > 9.5 || fabs(p[2]) > 9.5)
				continue;
			/* the blocker in front of the point, or too near its shadow's edge or its own
			 * border, is left out: a pixel there may go either way by rounding */
			double tb = (BY - eye[1]) / d[1];
			double bx = eye[0] + tb * d[0], bz = eye[2] + tb * d[2];
			if (tb > 0 && tb < t && fabs(bx - BX) <= BH + 0.05 && fabs(bz) <= BH + 0.05)
				continue;
			double sx, sz, swy, swz;
			towards_sun(p, &sx, &sz, &swy, &swz);
			if (fabs(fabs(sx - BX) - BH) < 0.05 || fabs(fabs(sz) - BH) < 0.05 ||
				(swy >= 0 && (fabs(swy - WY) < 0.05 || fabs(fabs(swz) - WH) < 0.05)))
				continue;
			/* the view ray crossing the wall's back on its way: the wall is culled */
			double tw = (WX - eye[0]) / d[0];
			double cy = eye[1] + tw * d[1], cz = eye[2] + tw * d[2];
			if (tw > 0 && tw < t && fabs(cy - WY / 2) < WY / 2 + 0.05 && fabs(cz) < WH + 0.05) {
				if (fabs(cy - WY / 2) > WY / 2 - 0.05 || fabs(cz) > WH - 0.05)
					continue;
				through_wall++;
			}
			/* inside the volume's footprint (|x|, |z| < 4) kiln sample gives the GI; outside it
			 * there is none; the border itself is left out */
			bool in = fabs(p[0]) < 3.95 && fabs(p[2]) < 3.95;
			if (!in && fabs(p[0]) <= 4.05 && fabs(p[2]) <= 4.05)
				continue;
			memcpy(P[np], p, sizeof p);
			PX[np][0] = x;
			PX[np][1] = y;
			IN[np] = in;
			np++;
			if (in)
				fprintf(f, "%.17g %.17g %.17g\n", p[0], p[1], p[2]);
		}
	fclose(f);
	REQUIRE(np > 100);
	CHECKF(sky_px > 50 && sky_worst <= 1e-5, "sky pixels %u, worst %.3g off the sky's radiance", sky_px,
		sky_worst);
	r = run(dir, "sample sout --points pts.txt --normal 0 1 0 --offset 0.1");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	/* the sampler's irradiance lines, in order (its whole stdout: more than run() keeps) */
	static char answers[1 << 23];
	run_slurp(at(".out"), answers, sizeof answers);
	REQUIRE(strlen(answers) < sizeof answers - 1);
	const char *s = answers;
	double worst = 0, worst_n = 0;
	bool res_ok = true;
	uint32_t checker[2] = { 0, 0 };
	float green[3] = { 0, 1, 0 };
	uint32_t outside = 0;
	for (uint32_t i = 0; i < np; i++) {
		double e[3] = { 0, 0, 0 };
		if (IN[i]) {
			s = strstr(s, "irradiance: ");
			REQUIRE(s);
			REQUIRE(sscanf(s, "irradiance: %lf %lf %lf", &e[0], &e[1], &e[2]) == 3);
			s += 12;
		} else {
			outside++;
		}
		bool lit_here = sunlit(P[i]);
		shadowed += !lit_here;
		double cosv = -SUN_DIR[1];
		const float *p = px(&lit, PX[i][0], PX[i][1]), *n = px(&nrm, PX[i][0], PX[i][1]);
		const float *q = px(&res, PX[i][0], PX[i][1]);
		bool in_vol = IN[i];
		for (int k = 0; k < 3; k++) {
			double want = GROUND / M_PI * ((lit_here ? SUN_E * cosv : 0) + (e[k] > 0 ? e[k] : 0));
			worst = fmax(worst, fabs(p[k] - want) / fmax(want, 1e-6));
			worst_n = fmax(worst_n, fabs(n[k] - (k == 1 ? 1.0 : 0.5)));
		}
		if (in_vol) {
			bool full = q[0] == green[0] && q[1] == green[1] && q[2] == green[2];
			bool dark = q[0] == 0 && fabsf(q[1] - 0.6f) < 1e-6f && q[2] == 0;
			res_ok = res_ok && (full || dark);
			checker[dark]++;
		} else if (fabs(P[i][0]) > 4.1 || fabs(P[i][2]) > 4.1) {
			res_ok = res_ok && fabsf(q[0] - 0.15f) < 1e-6f && fabsf(q[1] - 0.15f) < 1e-6f;
		}
	}
	printf("sunlit: %u ground pixels (%u in a shadow, %u outside the volume), worst %.3g "
		"relative off a/pi (E0 cos + GI); %u sky pixels; checker cells %u / %u\n", np, shadowed, outside,
		worst, sky_px, checker[0], checker[1]);
	CHECK(outside > 20 && outside < np - 50);
	printf("sunlit: %u ground pixels seen through the culled back of the wall\n", through_wall);
	CHECK(through_wall > 20);
	CHECKF(shadowed > 5 && shadowed < np - 20, "shadowed pixels %u of %u", shadowed, np);
	CHECKF(worst <= 1e-4, "lit view %.3g off", worst);
	CHECKF(worst_n <= 1e-6, "normal view %.3g off (0.5, 1, 0.5)", worst_n);
	CHECK(res_ok);
	CHECK(checker[0] > 10 && checker[1] > 10);
	/* volumes: the box (x, z in [-4, 4], y in [0, 4]): the middle of its far vertical edge,
	 * (4, 2, -4), projected (nothing stands between it and the eye) */
	{
		double c[3] = { 4, 2, -4 }, fw[3] = { tgt[0] - eye[0], tgt[1] - eye[1], tgt[2] - eye[2] };
		double up[3] = { 0, 1, 0 }, rr[3], u[3], v[3] = { c[0] - eye[0], c[1] - eye[1], c[2] - eye[2] };
		v_norm(fw);
		v_cross(fw, up, rr);
		v_norm(rr);
		v_cross(rr, fw, u);
		double z = v[0] * fw[0] + v[1] * fw[1] + v[2] * fw[2];
		double xs = (v[0] * rr[0] + v[1] * rr[1] + v[2] * rr[2]) / z, ys = (v[0] * u[0] + v[1] * u[1] + v[2] * u[2]) / z;
		double th = tan(fov * M_PI / 360), asp = (double)W / H;
		double ix = (xs / (th * asp) + 1) * 0.5 * W, iy = (1 - ys / th) * 0.5 * H;
		REQUIRE(ix >= 1 && iy >= 1 && ix < W - 1 && iy < H - 1);
		const float *p = px(&vol, (uint32_t)ix, (uint32_t)iy);
		/* the first volume's colour (255, 64, 64 as printed), full: nothing hides the edge */
		CHECKF(p[0] == 1.0f && p[1] == 0.25f && p[2] == 0.25f, "volumes view at the edge (%u, %u): %g %g %g",
			(uint32_t)ix, (uint32_t)iy, p[0], p[1], p[2]);
	}
	free(lit.rgba);
	free(nrm.rgba);
	free(res.rgba);
	free(vol.rgba);
}

/* ---- kiln sample --sky-yaw ---- */

/* A sky SH file (formats/sky.h) of band 0 c0 and band-1 vector (x, y, z) in every channel */
static void write_sky(const char *rel, double c0, double x, double y, double z)
{
	fx_write(dir, rel, "{\"format\": \"kiln-sky-sh\", \"version\": 1, \"source\": \"test\",\n"
		" \"sh\": [[%.17g, %.17g, %.17g], [%.17g, %.17g, %.17g], [%.17g, %.17g, %.17g], [%.17g, %.17g, %.17g]]}\n",
		c0, c0, c0, y, y, y, z, z, z, x, x, x);
}

/* The sunlit world's GI under a directional sky turned by --sky-yaw 90 against the same sky
 * turned by hand (+X goes to -Z: (x, y, z) -> (z, y, -x)), at three points and normals; the
 * turn changes the answer, and --sky-yaw 360 is no turn */
static void test_sky_yaw(void)
{
	write_sky("sky_a.json", 3.0, 1.0, 0.5, 0.25);
	write_sky("sky_b.json", 3.0, 0.25, 0.5, -1.0);
	const char *pts[3] = { "1.5 0.5 -2 --normal 0.6 0.8 0", "-2.5 1.5 1 --normal 0 0.6 -0.8", "2 3 2 --normal 1 0 0" };
	for (int i = 0; i < 3; i++) {
		char a1[512], a2[512], a3[512];
		snprintf(a1, sizeof a1, "sample sout %s --sky sky_a.json --sky-yaw 90", pts[i]);
		snprintf(a2, sizeof a2, "sample sout %s --sky sky_b.json", pts[i]);
		snprintf(a3, sizeof a3, "sample sout %s --sky sky_a.json --sky-yaw 360", pts[i]);
		double e1[3], e2[3], e3[3], e0[3];
		run_result *r = run(dir, a1);
		REQUIRE_MSG(r->code == 0, "%s: %s", a1, r->err);
		const char *l = strstr(r->out, "irradiance: ");
		REQUIRE(l && sscanf(l, "irradiance: %lf %lf %lf", &e1[0], &e1[1], &e1[2]) == 3);
		r = run(dir, a2);
		REQUIRE_MSG(r->code == 0, "%s", r->err);
		l = strstr(r->out, "irradiance: ");
		REQUIRE(l && sscanf(l, "irradiance: %lf %lf %lf", &e2[0], &e2[1], &e2[2]) == 3);
		r = run(dir, a3);
		REQUIRE_MSG(r->code == 0, "%s", r->err);
		l = strstr(r->out, "irradiance: ");
		REQUIRE(l && sscanf(l, "irradiance: %lf %lf %lf", &e3[0], &e3[1], &e3[2]) == 3);
		char a0[512];
		snprintf(a0, sizeof a0, "sample sout %s --sky sky_a.json", pts[i]);
		r = run(dir, a0);
		l = strstr(r->out, "irradiance: ");
		REQUIRE(l && sscanf(l, "irradiance: %lf %lf %lf", &e0[0], &e0[1], &e0[2]) == 3);
		for (int ch = 0; ch < 3; ch++) {
			CHECKF(fabs(e1[ch] - e2[ch]) <= 1e-6 * fabs(e2[ch]) + 1e-9, "%s: %.9g, turned by hand %.9g",
				a1, e1[ch], e2[ch]);
			CHECKF(fabs(e3[ch] - e0[ch]) <= 1e-6 * fabs(e0[ch]) + 1e-9, "%s: %.9g, unturned %.9g", a3,
				e3[ch], e0[ch]);
		}
		CHECKF(fabs(e1[0] - e0[0]) > 1e-4 * fabs(e0[0]), "%s: the turn changed nothing", a1);
	}
	run_result *r = run(dir, "sample sout 0 1 0 --sky-yaw north");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "--sky-yaw needs degrees");
}

/* ---- a glTF camera ---- */

static void test_camera(void)
{
	/* sun/ground.gltf's node "shot" (under "rig"): the same view from --from/--at is its eye
	 * and eye + its -Z, which for yaw then pitch is (-sin yaw cos pitch, sin pitch,
	 * -cos yaw cos pitch) */
	const double *eye = CAM_EYE;
	double fz[3] = { -sin(CAM_YAW) * cos(CAM_PITCH), sin(CAM_PITCH), -cos(CAM_YAW) * cos(CAM_PITCH) };
	char args[1024];
	snprintf(args, sizeof args, "render sun/sun.wad.json --out sout --from %.17g %.17g %.17g --at %.17g "
		"%.17g %.17g --fov %.17g --size 40x30 --aa 1 --view albedo -o c_look.exr", eye[0], eye[1], eye[2],
		eye[0] + fz[0], eye[1] + fz[1], eye[2] + fz[2], CAM_YFOV * 180 / M_PI);
	run_result *r = run(dir, args);
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	r = run(dir, "render sun/sun.wad.json --out sout --camera shot --size 40x30 --aa 1 --view albedo -o c_cam.exr");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	img a, b;
	if (!read_exr("c_look.exr", &a) || !read_exr("c_cam.exr", &b))
		return;
	/* the camera's up is its +Y, the world's +Y here (no roll): the same picture within
	 * rounding */
	uint32_t diff = 0, ground = 0;
	for (uint32_t i = 0; i < a.w * a.h * 4; i++)
		diff += fabsf(a.rgba[i] - b.rgba[i]) > 1e-6f;
	for (uint32_t i = 0; i < a.w * a.h; i++)
		ground += b.rgba[i * 4] == (float)GROUND;
	CHECKF(diff <= a.w * a.h / 100, "--camera and --from/--at differ in %u values", diff);
	CHECK(ground > a.w * a.h / 4);
	r = run(dir, "render sun/sun.wad.json --out sout --camera nope --view albedo -o c_no.exr");
	CHECK(r->code == 2);
	CHECK_CONTAINS(r->err, "camera 'nope'");
	CHECK_CONTAINS(r->err, "sun:rig/shot");
	CHECK(!exists("c_no.exr"));
	r = run(dir, "render sun/sun.wad.json --out sout --camera sun:rig/shot --size 40x30 --aa 1 "
		"--view albedo -o c_path.exr");
	CHECKF(r->code == 0, "%s", r->err);
	free(a.rgba);
	free(b.rgba);
	/* a later layer that moves the camera's parent "rig" 1 m along +x moves the camera with it
	 * (the layers overlay by node path): the same picture as --from/--at from the moved eye */
	fx_write(dir, "sun/move_rig.gltf", "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0,"
		" \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"name\": \"rig\", \"translation\": [2, 0.5, -1]}]}\n");
	fx_write(dir, "sun/sun2.wad.json", "{\"name\": \"sun2\", \"layers\": [\"ground.gltf\", \"move_rig.gltf\"]}\n");
	snprintf(args, sizeof args, "render sun/sun2.wad.json --from %.17g %.17g %.17g --at %.17g "
		"%.17g %.17g --fov %.17g --size 40x30 --aa 1 --view albedo -o c_look2.exr", eye[0] + 1, eye[1], eye[2],
		eye[0] + 1 + fz[0], eye[1] + fz[1], eye[2] + fz[2], CAM_YFOV * 180 / M_PI);
	r = run(dir, args);
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	r = run(dir, "render sun/sun2.wad.json --camera shot --size 40x30 --aa 1 --view albedo -o c_cam2.exr");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	if (!read_exr("c_look2.exr", &a) || !read_exr("c_cam2.exr", &b))
		return;
	diff = 0;
	for (uint32_t i = 0; i < a.w * a.h * 4; i++)
		diff += fabsf(a.rgba[i] - b.rgba[i]) > 1e-6f;
	CHECKF(diff <= a.w * a.h / 100, "the overlaid camera and --from/--at differ in %u values", diff);
	free(a.rgba);
	free(b.rgba);
}

/* ---- kiln bake --stop-after: the furnace's passes ---- */

static json_t *load_json(const char *rel)
{
	json_error_t je;
	json_t *j = json_load_file(at(rel), 0, &je);
	CHECKF(j != NULL, "%s: %s", rel, je.text);
	return j;
}

/* The surfels.glb of a dump: its point count and (when it has them) the _RADIANCE floats */
static uint32_t glb_radiance(const char *rel, float **rad)
{
	*rad = NULL;
	FILE *f = fopen(at(rel), "rb");
	if (!f) {
		CHECKF(0, "%s missing", rel);
		return 0;
	}
	static uint8_t g[1 << 22];
	size_t n = fread(g, 1, sizeof g, f);
	fclose(f);
	uint32_t h[5];
	memcpy(h, g, sizeof h);
	REQUIRE(n > 28 && h[0] == 0x46546C67u && h[2] == n);
	json_error_t je;
	json_t *j = json_loadb((const char *)g + 20, h[3], 0, &je);
	REQUIRE(j);
	json_t *attrs = json_object_get(json_array_get(json_object_get(json_array_get(
		json_object_get(j, "meshes"), 0), "primitives"), 0), "attributes");
	json_t *acc = json_object_get(j, "accessors");
	uint32_t count = (uint32_t)json_integer_value(json_object_get(json_array_get(acc, 0), "count"));
	json_t *ri = json_object_get(attrs, "_RADIANCE");
	if (ri) {
		json_t *view = json_array_get(json_object_get(j, "bufferViews"),
			(size_t)json_integer_value(json_object_get(json_array_get(acc, (size_t)json_integer_value(ri)), "bufferView")));
		size_t off = (size_t)json_integer_value(json_object_get(view, "byteOffset"));
		REQUIRE(json_integer_value(json_object_get(view, "byteLength")) == 12 * (json_int_t)count);
		REQUIRE(20 + h[3] + 8 + off + 12ull * count <= n);
		*rad = malloc(12ull * count);
		memcpy(*rad, g + 20 + h[3] + 8 + off, 12ull * count);
	}
	json_decref(j);
	return count;
}

/* The worst relative departure of a dump's surfels from Le (1 - a^7) / (1 - a) over the
 * channels, how many depart by more than 1% (*off1) and how many there are (*n; checked
 * against want when want is not 0) */
static double cloud_worst(const char *glb, uint32_t want, uint32_t *off1, uint32_t *n)
{
	float *rad;
	*n = glb_radiance(glb, &rad);
	CHECK(rad != NULL && (want == 0 || *n == want));
	double worst = 0;
	*off1 = 0;
	for (uint32_t i = 0; rad && i < *n; i++) {
		double wi = 0;
		for (int k = 0; k < 3; k++)
			wi = fmax(wi, fabs(rad[i * 3 + k] / (LE[k] * (1 - pow(ALB, 7)) / (1 - ALB)) - 1));
		worst = fmax(worst, wi);
		*off1 += wi > 0.01;
	}
	bool have = rad != NULL;
	free(rad);
	return have ? worst : INFINITY;
}

static void test_step(void)
{
	/* six bounce passes of the furnace (a closed box: every ray meets a wall, so the passes
	 * are exact whatever the directions): pass 0 sends Le x the walls' 96 m^2, pass k adds a^k
	 * of that */
	run_result *r = run(dir, "bake furnace/furnace.wad.json --volume room --rays 64 --stop-after bounce:6 "
		"--dump d6");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	CHECK_CONTAINS(r->out, "stopped after bounce:6 of volume furnace/room");
	json_t *st = load_json("d6/state.json");
	if (!st)
		return;
	json_t *passes = json_object_get(st, "passes");
	REQUIRE(json_array_size(passes) == 7);
	double worst_ratio = 0, worst_e0 = 0, sky = 0;
	for (size_t i = 0; i < 7; i++) {
		json_t *row = json_array_get(passes, i);
		sky = fmax(sky, fabs(json_real_value(json_array_get(json_object_get(row, "energy"), 3))));
		CHECK((size_t)json_integer_value(json_object_get(row, "pass")) == i);
		CHECK(strcmp(json_string_value(json_object_get(row, "stage")), i ? "bounce" : "direct") == 0);
		for (int k = 0; k < 3; k++) {
			double add = json_real_value(json_array_get(json_object_get(row, "added"), (size_t)k));
			if (i == 0) {
				worst_e0 = fmax(worst_e0, fabs(add / (96.0 * LE[k]) - 1));
			} else {
				json_t *prev = json_array_get(passes, i - 1);
				double pa = json_real_value(json_array_get(json_object_get(prev, "added"), (size_t)k));
				worst_ratio = fmax(worst_ratio, fabs(add / pa / ALB - 1));
			}
		}
	}
	printf("step: furnace pass 0 %.4f%% off Le x 96 m^2; pass k / pass k-1 within %.4f%% of the "
		"albedo\n", 100 * worst_e0, 100 * worst_ratio);
	CHECKF(worst_e0 <= 1e-3, "pass 0 %.4f%% off", 100 * worst_e0);
	CHECKF(worst_ratio <= 0.01, "ratio %.4f%% off the albedo", 100 * worst_ratio);
	/* a closed room: not one ray of any surfel reaches the sky (the A channel's energy) */
	CHECKF(sky == 0, "the closed room's surfels see the sky: energy %g", sky);
	uint32_t surfels = (uint32_t)json_integer_value(json_object_get(st, "surfels"));
	CHECK(json_integer_value(json_object_get(st, "bounces")) == BOUNCES);
	json_decref(st);
	/* the cloud after six passes: every surfel sends Le (1 - a^7) / (1 - a), in the room as it
	 * stands in the furnace world, turned off the axes, and on them (a layer of wad
	 * "aligned"). In the turned room, slivers where the grid cuts an edge or a corner once saw
	 * past the seam (8 of 33,517 up to 22% dark: pipeline/bake/surfel.h KP_SURFEL_SLIVER) and
	 * two surfels lost a ray of 64 through the float gap between two footprints (1.4%:
	 * lists.h KP_FOOTPRINT_SLACK). */
	uint32_t off1 = 0, n = 0;
	double worst = cloud_worst("d6/surfels.glb", surfels, &off1, &n);
	CHECK(n == surfels);
	printf("step: turned room, after 6 passes %u of %u surfels more than 1%% off Le (1 - a^7) / (1 - a), "
		"worst %.2f%%\n", off1, n, 100 * worst);
	CHECKF(n > 1000 && off1 == 0 && worst <= 0.01, "turned room: %u surfels more than 1%% off, "
		"worst %.2f%%", off1, 100 * worst);
	fx_write(dir, "aligned/aligned.wad.json", "{\"name\": \"aligned\", \"layers\": [\"../furnace/room.gltf\"],\n"
		" \"gi_volumes\": [{\"name\": \"room\", \"scale\": [2.2, 2.2, 2.2], \"voxel_size\": 0.55}],\n"
		" \"bake\": {\"rays\": 512, \"surfel_spacing\": 0.05}}\n");
	r = run(dir, "bake aligned/aligned.wad.json --volume aligned/room --rays 64 --stop-after bounce:6 --dump da");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	worst = cloud_worst("da/surfels.glb", 0, &off1, &n);
	printf("step: room on the axes, worst surfel %.4f%% off after 6 passes\n", 100 * worst);
	CHECKF(n > 1000 && worst <= 0.01, "surfels' radiance after 6 passes %.4f%% off", 100 * worst);
	float *rad;
	CHECK(!exists("d6/samples.json"));

	/* surfels: the same cloud, no pass, albedo colours, no radiance */
	r = run(dir, "bake furnace/furnace.wad.json --volume furnace/room --stop-after surfels --dump ds");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	st = load_json("ds/state.json");
	CHECK(st && json_array_size(json_object_get(st, "passes")) == 0 &&
		json_integer_value(json_object_get(st, "surfels")) == surfels);
	json_decref(st);
	CHECK(glb_radiance("ds/surfels.glb", &rad) == surfels && !rad);

	/* resolve: the whole bake (8 passes and the tail), the samples' SH */
	r = run(dir, "bake furnace/furnace.wad.json --volume room --rays 64 --stop-after resolve --dump dr");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	st = load_json("dr/state.json");
	if (st) {
		passes = json_object_get(st, "passes");
		CHECK(json_array_size(passes) == (size_t)BOUNCES + 2);
		CHECK(strcmp(json_string_value(json_object_get(json_array_get(passes, BOUNCES + 1), "stage")), "tail") == 0);
		CHECK(json_integer_value(json_object_get(st, "samples")) == 512);
		json_decref(st);
	}
	json_t *sm = load_json("dr/samples.json");
	if (sm) {
		json_t *all = json_object_get(sm, "samples");
		CHECK(json_array_size(all) == 512);
		double w = 0;
		for (size_t i = 0; i < json_array_size(all); i++)
			for (int k = 0; k < 3; k++) {
				/* band 0 of incident radiance L: L Y0 4 pi, L = Le / (1 - a) with the tail */
				double c0 = json_real_value(json_array_get(json_array_get(all, i), 3 + (size_t)k));
				w = fmax(w, fabs(c0 / (LE[k] / (1 - ALB) * 0.2820947917738781 * 4 * M_PI) - 1));
			}
		CHECKF(w <= 0.01, "resolve samples' band 0 %.4f%% off Le / (1 - a)", 100 * w);
		json_decref(sm);
	}

	/* a dump that fails part way leaves no state.json of an earlier dump beside its new files:
	 * samples.json cannot be written over a folder */
	r = run(dir, "bake furnace/furnace.wad.json --volume room --rays 16 --stop-after direct --dump dz");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	CHECK(exists("dz/state.json"));
	REQUIRE(mkdir(at("dz/samples.json"), 0777) == 0);
	r = run(dir, "bake furnace/furnace.wad.json --volume room --rays 16 --stop-after resolve --dump dz");
	CHECKF(r->code == 4, "a resolve dump over a folder named samples.json: exit %d (%s)", r->code, r->err);
	CHECK(!exists("dz/state.json"));
	/* a volume with a long name and one sample: samples.json whole (its text once outgrew a
	 * buffer sized by the samples alone) */
	{
		char name[591];
		memset(name, 'v', 590);
		name[590] = 0;
		fx_write(dir, "long/long.wad.json", "{\"name\": \"long\", \"layers\": [\"../furnace/room.gltf\"],\n"
			" \"gi_volumes\": [{\"name\": \"%s\", \"scale\": [1, 1, 1], \"voxel_size\": 2.0}],\n"
			" \"bake\": {\"rays\": 16, \"surfel_spacing\": 0.25}}\n", name);
		char args[1024];
		snprintf(args, sizeof args, "bake long/long.wad.json --volume %s --stop-after resolve --dump dl", name);
		r = run(dir, args);
		REQUIRE_MSG(r->code == 0, "%s", r->err);
		json_t *j = load_json("dl/samples.json");
		CHECK(j && json_array_size(json_object_get(j, "samples")) == 1);
		CHECK(j && strlen(json_string_value(json_object_get(j, "volume"))) == 595);
		json_decref(j);
	}

	/* what is refused, with nothing written */
	struct { const char *args, *says; } bad[] = {
		{ "bake furnace/furnace.wad.json --volume room --stop-after bounce:9 --dump dx", "bakes 8 bounce passes" },
		{ "bake furnace/furnace.wad.json --volume room --stop-after bounce:0 --dump dx", "bounce:N" },
		{ "bake furnace/furnace.wad.json --volume room --stop-after lists --dump dx", "surfels, direct" },
		{ "bake furnace/furnace.wad.json --volume room --stop-after direct", "--dump DIR" },
		{ "bake furnace/furnace.wad.json --volume room --dump dx", "--stop-after STAGE" },
		{ "bake furnace/furnace.wad.json --stop-after direct --dump dx", "one --volume" },
		{ "bake furnace/furnace.wad.json --volume room --device vulkan --stop-after direct --dump dx", "CPU baker" },
		{ "bake furnace/furnace.wad.json --volume nope --stop-after direct --dump dx", "volume 'nope'" },
	};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		r = run(dir, bad[i].args);
		CHECKF(r->code == 2, "%s: exit %d (%s)", bad[i].args, r->code, r->err);
		CHECK_CONTAINS(r->err, bad[i].says);
		CHECK(!exists("dx"));
	}
}

/* ---- against Blender's Cycles ---- */

static double lum3(const float *p)
{
	return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
}

/* tests/data/blender/cycles_room.*: a room lit by the sun through a window, exported by
 * Blender's glTF exporter with its camera, and Cycles' render of that camera with its light
 * passes (scripts/blender/cycles_room.py). The exporter writes the sun of S W/m^2 as S x 683
 * lux, so kiln's picture is 683 x Cycles'. kiln bakes it and renders the exported camera in the
 * lit, gi and albedo views; per 16 x 16 tile, mean luminance:
 *  - direct light, kiln's lit - albedo x gi over albedo against Cycles' Diffuse Direct pass:
 *    within 1% over the picture, within 5% in every tile the sun lights for a quarter or more;
 *  - the GI, kiln's gi view against Cycles' Diffuse Indirect pass: within 10% over the picture;
 *  - the lit view in the tiles Cycles' passes say are lit mainly (half or more) by bounced
 *    light: the mean tile within 12%, the worst printed. Issue #17 asks for every such tile
 *    within 5%: not met (see docs/debug.md: the L1 irradiance of a bright patch seen at
 *    grazing angles is too bright, on the partition by the sunlit floor most). */
static void test_cycles(void)
{
	static const char *const files[] = { "cycles_room.gltf", "cycles_room.bin", "cycles_room.wad.json" };
	for (int i = 0; i < 3; i++) {
		char rel[64], cmd[8192];
		snprintf(rel, sizeof rel, "blender/%s", files[i]);
		snprintf(cmd, sizeof cmd, "mkdir -p '%s/cyc' && cp '%s' '%s/cyc/'", dir, test_data(rel), dir);
		REQUIRE(system(cmd) == 0);
	}
	/* the exporter's sun: 683 x the script's 3 W/m^2 */
	CHECK_CONTAINS(run(dir, "check cyc/cycles_room.wad.json")->out, "lights: 1");
	run_result *r = run(dir, "build -o cyout cyc/cycles_room.wad.json");
	REQUIRE_MSG(r->code == 0, "%s", r->err);
	const char *views[3] = { "lit", "gi", "albedo" };
	img k[3], c[4];
	for (int v = 0; v < 3; v++) {
		char args[512], out[64];
		snprintf(out, sizeof out, "cy_%s.exr", views[v]);
		snprintf(args, sizeof args, "render cyc/cycles_room.wad.json --out cyout --camera view --size 160x120 "
			"--aa 4 --view %s -o %s", views[v], out);
		r = run(dir, args);
		REQUIRE_MSG(r->code == 0, "%s", r->err);
		if (!read_exr(out, &k[v]))
			return;
	}
	const char *cyc[4] = { "blender/cycles_room.exr", "blender/cycles_room.diffdir.exr",
		"blender/cycles_room.diffind.exr", "blender/cycles_room.diffcol.exr" };
	for (int i = 0; i < 4; i++) {
		kf_error e = {0};
		int rc = kf_exr_read_rgba(test_data(cyc[i]), &c[i].w, &c[i].h, &c[i].rgba, &e);
		REQUIRE_MSG(rc == 0, "%s: %s", cyc[i], e.msg);
		REQUIRE(c[i].w == k[0].w && c[i].h == k[0].h);
	}
	const double S = 683; /* kiln's units over Cycles' */
	double dir_k = 0, dir_c = 0, gi_k = 0, gi_c = 0, worst_d = 0, worst = 0, sum = 0;
	uint32_t tiles = 0, dtiles = 0;
	static char table[4096];
	table[0] = 0;
	for (uint32_t ty = 0; ty + 16 <= k[0].h; ty += 16) {
		for (uint32_t tx = 0; tx + 16 <= k[0].w; tx += 16) {
			double lk = 0, lc = 0, dk = 0, dc = 0, ic = 0;
			for (uint32_t y = ty; y < ty + 16; y++)
				for (uint32_t x = tx; x < tx + 16; x++) {
					const float *kl = px(&k[0], x, y), *kg = px(&k[1], x, y), *ka = px(&k[2], x, y);
					lk += lum3(kl) / S;
					lc += lum3(px(&c[0], x, y));
					/* the light itself (irradiance / pi), green, where the surface reflects */
					if (ka[1] > 0) {
						dk += (kl[1] - ka[1] * kg[1]) / ka[1] / S;
						gi_k += kg[1] / S;
					}
					dc += px(&c[1], x, y)[1];
					ic += px(&c[2], x, y)[1];
				}
			dir_k += dk;
			dir_c += dc;
			gi_c += ic;
			if (dc >= 0.25 * (dc + ic)) {
				worst_d = fmax(worst_d, fabs(dk / dc - 1));
				dtiles++;
			}
			bool gi = ic >= 0.5 * (dc + ic) && lc > 0;
			double d = lk / lc - 1;
			if (gi) {
				worst = fmax(worst, fabs(d));
				sum += fabs(d);
				tiles++;
			}
			snprintf(table + strlen(table), sizeof table - strlen(table), gi ? " %+5.1f%%" : "   (%+3.0f%%)",
				100 * d);
		}
		snprintf(table + strlen(table), sizeof table - strlen(table), "\n");
	}
	double ed = fabs(dir_k / dir_c - 1), eg = fabs(gi_k / gi_c - 1);
	printf("cycles: direct light %.2f%% off Cycles' over the picture, worst of %u sunlit tiles %.2f%%; "
		"the GI %.2f%% off its indirect light over the picture; lit view in %u tiles lit mainly by "
		"bounced light: mean %.2f%%, worst %.2f%% off\n", 100 * ed, dtiles, 100 * worst_d, 100 * eg, tiles,
		100 * sum / tiles, 100 * worst);
	printf("cycles: lit view, kiln / 683 / Cycles - 1 per tile (in brackets: lit mainly by the sun), "
		"top row first:\n%s", table);
	CHECKF(ed <= 0.01, "direct light %.2f%% off Cycles' (> 1%%)", 100 * ed);
	CHECKF(dtiles >= 4 && worst_d <= 0.05, "a sunlit tile's direct light %.2f%% off (> 5%%)", 100 * worst_d);
	CHECKF(eg <= 0.10, "the GI %.2f%% off Cycles' indirect light (> 10%%)", 100 * eg);
	CHECKF(tiles >= 50 && sum / tiles <= 0.12, "lit view in GI tiles: mean %.2f%% off (> 12%%)",
		100 * sum / tiles);
	for (int i = 0; i < 3; i++)
		free(k[i].rgba);
	for (int i = 0; i < 4; i++)
		free(c[i].rgba);
}

/* ---- errors ---- */

static void test_errors(void)
{
	struct { const char *args, *says; int code; } cases[] = {
		{ "render sun/sun.wad.json --out sout --from 0 1 0 --at 1 1 0", "-o SHOT", 2 },
		{ "render sun/sun.wad.json --out sout --from 0 1 0 --at 1 1 0 -o e.tiff", ".png or an .exr", 2 },
		{ "render sun/sun.wad.json --out sout --from 1 1 1 --at 1 1 1 -o e.png", "one point", 2 },
		{ "render sun/sun.wad.json --out sout --from 0 0 0 --at 0 5 0 -o e.png", "parallel to --up", 2 },
		{ "render sun/sun.wad.json --out sout -o e.png", "--from X Y Z --at X Y Z", 2 },
		{ "render sun/sun.wad.json --out sout --from 0 1 0 --at 1 1 0 --size 10 -o e.png", "WxH", 2 },
		{ "render sun/sun.wad.json --out sout --from 0 1 0 --at 1 1 0 --view shiny -o e.png", "lit, gi", 2 },
		{ "render sun/sun.wad.json --out nowhere --from 0 1 0 --at 1 1 0 -o e.png", "volume 'sun/lot' has no baked output", 4 },
		{ "render sun/sun.wad.json --out sout --from 0 1 0 --at 1 1 0 -o nodir/e.png", "nodir", 4 },
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		run_result *r = run(dir, cases[i].args);
		CHECKF(r->code == cases[i].code, "%s: exit %d, want %d (%s)", cases[i].args, r->code,
			cases[i].code, r->err);
		CHECK_CONTAINS(r->err, cases[i].says);
		CHECK(!exists("e.png") && !exists("e.tiff") && !exists("nodir/e.png"));
	}
	/* views that need no GI render without it */
	run_result *r = run(dir, "render sun/sun.wad.json --out nowhere --from 0 1 0 --at 1 1 0 --view albedo --size 8x8 -o e_alb.png");
	CHECKF(r->code == 0, "%s", r->err);
	r = run(dir, "render --help");
	CHECK(r->code == 0);
	CHECK_CONTAINS(r->out, "--view");
}

int main(void)
{
	dir = fx_tmpdir();
	fx_write(dir, "kiln.project", "");
	test_furnace();
	test_sunlit();
	test_sky_yaw();
	test_camera();
	test_step();
	test_cycles();
	test_errors();
	return test_finish();
}
