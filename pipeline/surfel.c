/* surfel.c - triangles to surfels: a software rasterizer along each triangle's dominant axis.
 *
 * The seed hijacks the GPU rasterizer ("it simply samples triangles on a regular grid for us");
 * this is the same sampling on the CPU: the grid points are world-aligned pixel centres
 * ((i + 0.5) * spacing) in the plane of the two axes other than the normal's largest
 * component, so neighbouring triangles of one surface sample one shared grid. Vertices are
 * snapped to 1/256 of the spacing and edge functions are exact int64, so the top-left rule
 * gives every grid point on a shared edge to exactly one triangle: no holes (sky leaks) and
 * no doubled surfels along the diagonals of every quad. */
#include "surfel.h"

#include <math.h>
#include <pthread.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "bake_threads.h"

enum { SUBPIX = 256 };                 /* fixed-point steps per grid cell (8 sub-pixel bits) */
static const double COORD_LIMIT = 1073741824.0; /* 2^30 steps: edge products stay in int64 */

static float srgb_lut[256];
static pthread_once_t srgb_once = PTHREAD_ONCE_INIT;

static void srgb_init(void)
{
	for (int i = 0; i < 256; i++) {
		double c = i / 255.0;
		srgb_lut[i] = (float)(c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4));
	}
}

void kp_image_sample(const kf_image *img, double u, double v, float out[4])
{
	if (!img || !img->rgba || img->width == 0 || img->height == 0 || !isfinite(u) || !isfinite(v)) {
		out[0] = out[1] = out[2] = out[3] = 1.0f;
		return;
	}
	pthread_once(&srgb_once, srgb_init);
	uint32_t w = img->width, h = img->height;
	/* texel centres at (i + 0.5) / w: repeat wrap (clamp and mirror differ only at borders) */
	double x = (u - floor(u)) * w - 0.5, y = (v - floor(v)) * h - 0.5;
	double fx0 = floor(x), fy0 = floor(y);
	double fx = x - fx0, fy = y - fy0;
	int64_t x0 = (int64_t)fx0, y0 = (int64_t)fy0;
	uint32_t xs[2] = { (uint32_t)((x0 % w + w) % w), (uint32_t)(((x0 + 1) % w + w) % w) };
	uint32_t ys[2] = { (uint32_t)((y0 % h + h) % h), (uint32_t)(((y0 + 1) % h + h) % h) };
	double wx[2] = { 1 - fx, fx }, wy[2] = { 1 - fy, fy };
	double acc[4] = { 0, 0, 0, 0 };
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			const uint8_t *t = img->rgba + ((size_t)ys[j] * w + xs[i]) * 4;
			double k = wx[i] * wy[j];
			acc[0] += k * srgb_lut[t[0]];
			acc[1] += k * srgb_lut[t[1]];
			acc[2] += k * srgb_lut[t[2]];
			acc[3] += k * (t[3] / 255.0);
		}
	for (int c = 0; c < 4; c++)
		out[c] = (float)acc[c];
}

void kp_surfels_free(kp_surfels *s)
{
	free(s->pos);
	free(s->normal);
	free(s->albedo);
	free(s->emission);
	free(s->area);
	free(s->half);
	free(s->corner);
	free(s->tri);
	free(s->flags);
	memset(s, 0, sizeof *s);
}

static int64_t floor_div(int64_t a, int64_t b)
{
	int64_t q = a / b;
	return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

typedef kp_tri_setup tri_setup; /* surfel.h */

static void tri_prepare(const kp_bake_scene *scene, const kp_bake_tri *t, double spacing,
	tri_setup *s)
{
	const float (*p)[3] = t->p;
	double e1[3], e2[3], c[3];
	for (int i = 0; i < 3; i++) {
		e1[i] = (double)p[1][i] - p[0][i];
		e2[i] = (double)p[2][i] - p[0][i];
	}
	c[0] = e1[1] * e2[2] - e1[2] * e2[1];
	c[1] = e1[2] * e2[0] - e1[0] * e2[2];
	c[2] = e1[0] * e2[1] - e1[1] * e2[0];
	double len = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
	s->area = 0.5 * len;
	/* the front is where the vertex normals point (bake.h); the geometric normal only gives
	 * the surfel's plane, which keeps one surface's surfels coplanar for the list stage's
	 * own-plane test and a two-sided pair exactly opposite */
	double side = 0;
	for (int v = 0; v < 3; v++)
		side += c[0] * t->n[v][0] + c[1] * t->n[v][1] + c[2] * t->n[v][2];
	double sgn = side < 0 ? -1.0 : 1.0;
	for (int i = 0; i < 3; i++)
		s->ng[i] = len > 0 ? sgn * c[i] / len : 0;
	int dom = 0;
	if (fabs(c[1]) > fabs(c[dom])) dom = 1;
	if (fabs(c[2]) > fabs(c[dom])) dom = 2;
	s->ax = (dom + 1) % 3;
	s->ay = (dom + 2) % 3;
	double scale = SUBPIX / spacing;
	for (int v = 0; v < 3; v++) {
		s->vi[v] = v;
		s->x[v] = llround(p[v][s->ax] * scale);
		s->y[v] = llround(p[v][s->ay] * scale);
	}
	int64_t a2 = (s->x[1] - s->x[0]) * (s->y[2] - s->y[0]) - (s->y[1] - s->y[0]) * (s->x[2] - s->x[0]);
	if (a2 < 0) { /* make it counter-clockwise so the interior is left of every edge */
		int64_t tx = s->x[1], ty = s->y[1];
		s->x[1] = s->x[2]; s->y[1] = s->y[2];
		s->x[2] = tx; s->y[2] = ty;
		s->vi[1] = 2; s->vi[2] = 1;
		a2 = -a2;
	}
	s->area2 = a2;
	for (int k = 0; k < 3; k++) {
		int j = (k + 1) % 3;
		int64_t dx = s->x[j] - s->x[k], dy = s->y[j] - s->y[k];
		/* exactly one of an edge and its reverse owns the points on it */
		s->bias[k] = (dy < 0 || (dy == 0 && dx > 0)) ? 0 : -1;
	}
	int64_t minx = s->x[0], maxx = s->x[0], miny = s->y[0], maxy = s->y[0];
	for (int v = 1; v < 3; v++) {
		if (s->x[v] < minx) minx = s->x[v];
		if (s->x[v] > maxx) maxx = s->x[v];
		if (s->y[v] < miny) miny = s->y[v];
		if (s->y[v] > maxy) maxy = s->y[v];
	}
	/* grid point i sits at i * SUBPIX + SUBPIX / 2 */
	s->ix0 = -floor_div(-(minx - SUBPIX / 2), SUBPIX);
	s->ix1 = floor_div(maxx - SUBPIX / 2, SUBPIX);
	s->iy0 = -floor_div(-(miny - SUBPIX / 2), SUBPIX);
	s->iy1 = floor_div(maxy - SUBPIX / 2, SUBPIX);
	const kp_bake_material *m = &scene->materials[t->material];
	s->two_sided = (t->flags & KP_TRI_TWO_SIDED) || m->double_sided;
}

static bool in_region(const kf_aabb *r, const double q[3])
{
	return q[0] >= r->lo.x && q[0] <= r->hi.x && q[1] >= r->lo.y && q[1] <= r->hi.y &&
		q[2] >= r->lo.z && q[2] <= r->hi.z;
}

/* Writes the surfel(s) at barycentrics lam (over original vertices) at index k (and k + 1 for
 * the back of a two-sided pair). */
static void emit(const kp_bake_scene *scene, const kp_bake_tri *t, uint32_t ti,
	const tri_setup *s, const double lam[3], const double q[3], double area, double half,
	kp_surfels *out, uint32_t k, uint8_t extra_flags)
{
	const kp_bake_material *m = &scene->materials[t->material];
	double uv[2] = { 0, 0 }, col[4] = { 0, 0, 0, 0 };
	for (int v = 0; v < 3; v++) {
		uv[0] += lam[v] * t->uv[v][0];
		uv[1] += lam[v] * t->uv[v][1];
		for (int c = 0; c < 4; c++)
			col[c] += lam[v] * t->color[v][c];
	}
	float tex[4] = { 1, 1, 1, 1 }, etex[4] = { 1, 1, 1, 1 };
	if (m->base_texture)
		kp_image_sample(m->base_texture, uv[0], uv[1], tex);
	if (m->emissive_texture)
		kp_image_sample(m->emissive_texture, uv[0], uv[1], etex);
	int sides = s->two_sided ? 2 : 1;
	for (int sd = 0; sd < sides; sd++) {
		uint32_t i = k + (uint32_t)sd;
		double sg = sd ? -1.0 : 1.0;
		for (int c = 0; c < 3; c++) {
			out->pos[i * 3 + c] = (float)q[c];
			out->normal[i * 3 + c] = (float)(sg * s->ng[c]);
			out->albedo[i * 3 + c] = (float)(m->base_color[c] * col[c] * tex[c]);
			out->emission[i * 3 + c] = (float)(m->emissive[c] * etex[c]);
		}
		out->area[i] = (float)area;
		out->half[i] = (float)half;
		out->tri[i] = ti;
		int dom = 3 - s->ax - s->ay;
		out->flags[i] = (uint8_t)(extra_flags | (s->two_sided ? KP_SURFEL_TWO_SIDED : 0) |
			(sd ? KP_SURFEL_BACK : 0) | (dom << KP_SURFEL_AXIS_SHIFT));
	}
}

/* Where and how coarsely surfels are kept: inside `keep` (the region, or the region grown
 * for far geometry); a grid cell whose nearest point lies r metres from the region (in the
 * sampling plane's two axes, so every triangle of a surface picks the same cells) may be
 * merged into cells of up to far_ratio * r (powers of two of the spacing, at most 2^MAX_LOD):
 * far geometry still occludes and reflects what leaves the region, at a cost that grows with
 * the log of its extent rather than its area. far_ratio 0: every cell at the spacing. */
typedef struct lod {
	kf_aabb keep, region;
	double far_ratio;
} lod;

enum { MAX_LOD = KP_SURFEL_MAX_LOD };

/* The coarsest level a level-`level` cell (ix, iy) may be merged into. */
static int cell_lod(const lod *lo, const tri_setup *s, double spacing, int level, int64_t ix,
	int64_t iy)
{
	if (!(lo->far_ratio > 0))
		return 0;
	const double *rl = &lo->region.lo.x, *rh = &lo->region.hi.x;
	double size = spacing * (double)(1 << level);
	double x0 = ix * size, y0 = iy * size;
	double dx = fmax(0.0, fmax(rl[s->ax] - (x0 + size), x0 - rh[s->ax]));
	double dy = fmax(0.0, fmax(rl[s->ay] - (y0 + size), y0 - rh[s->ay]));
	double want = lo->far_ratio * sqrt(dx * dx + dy * dy) / spacing;
	int l = 0;
	while (l < MAX_LOD && want >= (double)(2 << l))
		l++;
	return l;
}

/* Whether the level-`level` cell (ix, iy) is a leaf of the cell tree: coarse enough for its
 * distance, and no coarser ancestor is (each plane point lies in exactly one leaf). */
static bool cell_is_leaf(const lod *lo, const tri_setup *s, double spacing, int level,
	int64_t ix, int64_t iy)
{
	if (!(lo->far_ratio > 0))
		return level == 0;
	if (cell_lod(lo, s, spacing, level, ix, iy) < level)
		return false;
	for (int up = level + 1; up <= MAX_LOD; up++) {
		int64_t div = (int64_t)1 << (up - level);
		if (cell_lod(lo, s, spacing, up, floor_div(ix, div), floor_div(iy, div)) >= up)
			return false;
	}
	return true;
}

void kp_tri_prepare(const kp_bake_scene *scene, const kp_bake_tri *t, double spacing,
	kp_tri_setup *s)
{
	tri_prepare(scene, t, spacing, s);
}

bool kp_surfel_cell_is_leaf(const kf_aabb *region, double far_ratio, int ax, int ay,
	double spacing, int level, int64_t ix, int64_t iy)
{
	lod lo = { .keep = *region, .region = *region, .far_ratio = far_ratio };
	tri_setup s = { .ax = ax, .ay = ay };
	return cell_is_leaf(&lo, &s, spacing, level, ix, iy);
}

int kp_surfel_cell_lod(const kf_aabb *region, double far_ratio, int ax, int ay,
	double spacing, int level, int64_t ix, int64_t iy)
{
	lod lo = { .keep = *region, .region = *region, .far_ratio = far_ratio };
	tri_setup s = { .ax = ax, .ay = ay };
	return cell_lod(&lo, &s, spacing, level, ix, iy);
}

double kp_surfel_tri_corners(const kp_bake_tri *t, int a1, int a2, const double q[3], float corner[6])
{
	double h = 0;
	for (int v = 0; v < 3; v++) {
		double c1 = (double)t->p[v][a1] - (float)q[a1];
		double c2 = (double)t->p[v][a2] - (float)q[a2];
		corner[v * 2] = (float)c1;
		corner[v * 2 + 1] = (float)c2;
		h = fmax(h, fmax(fabs(c1), fabs(c2)));
	}
	return h;
}

/* kp_surfel_tri_corners written to out->corner for surfels k .. k + sides - 1 (none when out
 * is NULL); returns the largest |coordinate|. */
static double tri_corners(const kp_bake_tri *t, const tri_setup *s, const double q[3], kp_surfels *out,
	uint32_t k, uint32_t sides)
{
	float cr[6];
	double h = kp_surfel_tri_corners(t, s->ax, s->ay, q, cr);
	for (uint32_t sd = 0; out && sd < sides; sd++)
		memcpy(out->corner + (size_t)(k + sd) * 6, cr, sizeof cr);
	return h;
}

/* Counts (out == NULL) or writes from index base the surfels of triangle ti; returns the
 * count. */
static uint32_t tri_raster(const kp_bake_scene *scene, const lod *lo, uint32_t ti,
	double spacing, kp_surfels *out, uint32_t base)
{
	const kp_bake_tri *t = &scene->tris[ti];
	tri_setup s;
	tri_prepare(scene, t, spacing, &s);
	if (!(s.area > 0))
		return 0;
	uint32_t sides = s.two_sided ? 2 : 1;
	uint32_t n = 0, inside = 0;
	/* a grid cell's area on this plane: the share of the triangle a grid sample stands for
	 * (independent of how many of its samples the region clips away) */
	double dom = fmax(fabs(s.ng[0]), fmax(fabs(s.ng[1]), fabs(s.ng[2])));
	int top = lo->far_ratio > 0 ? MAX_LOD : 0;
	int64_t minx = s.x[0], maxx = s.x[0], miny = s.y[0], maxy = s.y[0];
	for (int v = 1; v < 3; v++) {
		if (s.x[v] < minx) minx = s.x[v];
		if (s.x[v] > maxx) maxx = s.x[v];
		if (s.y[v] < miny) miny = s.y[v];
		if (s.y[v] > maxy) maxy = s.y[v];
	}
	for (int level = 0; level <= top && s.area2 > 0; level++) {
		int64_t step = (int64_t)SUBPIX << level;
		double cell_area = spacing * spacing * (double)((int64_t)1 << (2 * level)) / dom;
		double half = 0.5 * spacing * (double)(1 << level);
		double inv = 1.0 / (double)s.area2;
		/* grid point i of this level sits at i * step + step / 2 */
		int64_t ix0 = -floor_div(-(minx - step / 2), step), ix1 = floor_div(maxx - step / 2, step);
		int64_t iy0 = -floor_div(-(miny - step / 2), step), iy1 = floor_div(maxy - step / 2, step);
		for (int64_t iy = iy0; iy <= iy1; iy++) {
			int64_t py = iy * step + step / 2;
			for (int64_t ix = ix0; ix <= ix1; ix++) {
				int64_t px = ix * step + step / 2;
				int64_t e[3];
				for (int k = 0; k < 3; k++) {
					int j = (k + 1) % 3;
					e[k] = (s.x[j] - s.x[k]) * (py - s.y[k]) - (s.y[j] - s.y[k]) * (px - s.x[k]);
				}
				if (e[0] + s.bias[0] < 0 || e[1] + s.bias[1] < 0 || e[2] + s.bias[2] < 0)
					continue;
				if (!cell_is_leaf(lo, &s, spacing, level, ix, iy))
					continue;
				inside++;
				/* barycentric of setup vertex k = edge function of the opposite edge */
				double lam[3];
				lam[s.vi[0]] = (double)e[1] * inv;
				lam[s.vi[1]] = (double)e[2] * inv;
				lam[s.vi[2]] = (double)e[0] * inv;
				double q[3];
				for (int c = 0; c < 3; c++)
					q[c] = lam[0] * t->p[0][c] + lam[1] * t->p[1][c] + lam[2] * t->p[2][c];
				if (!in_region(&lo->keep, q))
					continue;
				/* an edge surfel unless the square of its cell and its eight neighbours lies
				 * wholly inside the triangle (then every neighbour cell has its own surfel):
				 * the edge functions' minimum over that square's corners is
				 * e - (|dx| + |dy|) step */
				int edge = 0;
				for (int k = 0; k < 3; k++) {
					int j = (k + 1) % 3;
					int64_t ext = (llabs(s.x[j] - s.x[k]) + llabs(s.y[j] - s.y[k])) * step;
					edge |= e[k] - ext + s.bias[k] < 0;
				}
				if (out) {
					emit(scene, t, ti, &s, lam, q, cell_area, edge ? 2 * half : half, out, base + n,
						edge ? KP_SURFEL_EDGE : 0);
					if (edge)
						tri_corners(t, &s, q, out, base + n, sides);
				}
				n += sides;
			}
		}
	}
	if (inside == 0) {
		/* smaller than a cell (or a sliver between grid points): one surfel at the centroid so
		 * thin geometry still occludes and reflects */
		double lam[3] = { 1.0 / 3, 1.0 / 3, 1.0 / 3 }, q[3];
		for (int c = 0; c < 3; c++)
			q[c] = (t->p[0][c] + (double)t->p[1][c] + t->p[2][c]) / 3.0;
		if (in_region(&lo->keep, q)) {
			/* footprint: a square of the triangle's projected area, so it occludes about as
			 * much as the triangle does */
			if (out) {
				/* footprint: the triangle itself, its corners in the sampling plane relative
				 * to the surfel's (float) position; half bounds them */
				double h = tri_corners(t, &s, q, NULL, 0, 0);
				emit(scene, t, ti, &s, lam, q, s.area, h * (1 + 1e-6), out, base,
					KP_SURFEL_CENTROID);
				tri_corners(t, &s, q, out, base, sides);
			}
			n += sides;
		}
	}
	return n;
}

typedef struct sz_ctx {
	const kp_bake_scene *scene;
	const lod *lo;
	double spacing;
	uint32_t *counts;
	uint64_t *offsets;
	kp_surfels *out;
} sz_ctx;

static void sz_count(void *vctx, uint32_t worker, uint64_t b, uint64_t e)
{
	(void)worker;
	sz_ctx *c = vctx;
	for (uint64_t t = b; t < e; t++)
		c->counts[t] = tri_raster(c->scene, c->lo, (uint32_t)t, c->spacing, NULL, 0);
}

static void sz_fill(void *vctx, uint32_t worker, uint64_t b, uint64_t e)
{
	(void)worker;
	sz_ctx *c = vctx;
	for (uint64_t t = b; t < e; t++)
		if (c->counts[t])
			tri_raster(c->scene, c->lo, (uint32_t)t, c->spacing, c->out,
				(uint32_t)c->offsets[t]);
}

int kp_surfel_check_scene(const kp_bake_scene *scene, double spacing, kf_error *err)
{
	if (!(spacing > 0) || !isfinite(spacing))
		return kf_fail(err, KF_ERR_SCHEMA, "surfel spacing %g is not a positive length", spacing);
	double limit = COORD_LIMIT / SUBPIX * spacing;
	for (uint32_t t = 0; t < scene->tri_count; t++) {
		const kp_bake_tri *tr = &scene->tris[t];
		if (tr->material >= scene->material_count)
			return kf_fail(err, KF_ERR_SCHEMA, "triangle %u uses material %u of %u", t,
				tr->material, scene->material_count);
		for (int v = 0; v < 3; v++)
			for (int c = 0; c < 3; c++)
				if (!isfinite(tr->p[v][c]) || fabs(tr->p[v][c]) > limit)
					return kf_fail(err, tr->p[v][c] == tr->p[v][c] ? KF_ERR_LIMIT : KF_ERR_SCHEMA,
						"triangle %u vertex %d is at %g, beyond %g m for surfel spacing %g m", t, v,
						(double)tr->p[v][c], limit, spacing);
	}
	return 0;
}

int kp_surfelize(const kp_bake_scene *scene, double spacing, uint32_t threads,
	volatile sig_atomic_t *cancel, kp_surfels *out, kf_error *err)
{
	return kp_surfelize_far(scene, spacing, 0, 0, threads, cancel, out, err);
}

int kp_surfelize_far(const kp_bake_scene *scene, double spacing, double far_ratio,
	double far_extent, uint32_t threads, volatile sig_atomic_t *cancel, kp_surfels *out,
	kf_error *err)
{
	lod lo = { .keep = scene->region, .region = scene->region, .far_ratio = far_ratio };
	if (far_extent > 0) {
		lo.keep.lo = kf_v3_sub(lo.keep.lo, kf_v3(far_extent, far_extent, far_extent));
		lo.keep.hi = kf_v3_add(lo.keep.hi, kf_v3(far_extent, far_extent, far_extent));
	}
	memset(out, 0, sizeof *out);
	if (kp_surfel_check_scene(scene, spacing, err))
		return -1;
	sz_ctx c = { .scene = scene, .lo = &lo, .spacing = spacing };
	c.counts = malloc(sizeof *c.counts * (scene->tri_count ? scene->tri_count : 1));
	c.offsets = malloc(sizeof *c.offsets * (scene->tri_count ? scene->tri_count : 1));
	if (!c.counts || !c.offsets) {
		free(c.counts);
		free(c.offsets);
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for %u triangles", scene->tri_count);
	}
	if (kp_parallel_for(threads, scene->tri_count, 256, sz_count, &c, cancel)) {
		free(c.counts);
		free(c.offsets);
		return 1;
	}
	uint64_t total = 0;
	for (uint32_t t = 0; t < scene->tri_count; t++) {
		c.offsets[t] = total;
		total += c.counts[t];
	}
	if (total >= (1ull << 31)) {
		free(c.counts);
		free(c.offsets);
		return kf_fail(err, KF_ERR_LIMIT, "%llu surfels at %g m spacing: more than 2^31",
			(unsigned long long)total, spacing);
	}
	size_t n = total ? (size_t)total : 1;
	out->pos = malloc(n * 3 * sizeof(float));
	out->normal = malloc(n * 3 * sizeof(float));
	out->albedo = malloc(n * 3 * sizeof(float));
	out->emission = malloc(n * 3 * sizeof(float));
	out->area = malloc(n * sizeof(float));
	out->half = malloc(n * sizeof(float));
	out->corner = calloc(n * 6, sizeof(float));
	out->tri = malloc(n * sizeof(uint32_t));
	out->flags = malloc(n);
	if (!out->pos || !out->normal || !out->albedo || !out->emission || !out->area || !out->half || !out->corner || !out->tri ||
		!out->flags) {
		kp_surfels_free(out);
		free(c.counts);
		free(c.offsets);
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for %llu surfels",
			(unsigned long long)total);
	}
	out->count = (uint32_t)total;
	c.out = out;
	int rc = kp_parallel_for(threads, scene->tri_count, 256, sz_fill, &c, cancel);
	free(c.counts);
	free(c.offsets);
	if (rc) {
		kp_surfels_free(out);
		return 1;
	}
	return 0;
}
