// gi_sample.glsl - runtime lookup of kiln's baked GI volumes, for engines. The same algorithm
// as formats/sampler.c (the reference it is tested against: tests/test_glsl_sampler.c).
//
// Per volume the engine binds its four SH textures (the .kvol sections SHC0..SHC3, or the
// exported KTX2 files) as sampler3D with LINEAR filtering, CLAMP_TO_EDGE on all axes and one
// mip level: band 0 as R16G16B16A16_SFLOAT (or R32G32B32A32_SFLOAT), band 1 as R8G8B8A8_UNORM
// (or R32G32B32A32_SFLOAT, then scale 1 and bias 0), plus a GiVolume block (std140) with the
// inverse box transform and the band-1 scale and bias from the file's HEAD section (index.json
// lists every texture and these constants as "textures" and "gi_volume": docs/engine.md).
//
// Variable resolution (.kvol layout 1, formats/README.md): the four textures are the atlas
// and two more are bound (exported as <volume>.indirection.ktx2 and <volume>.blocks.ktx2):
// the indirection (section INDR) as a usampler3D of R32_UINT, one
// texel per cell, and the per-block band-1 scale and bias (section BLKS) as a sampler2D of
// R32G32B32A32_SFLOAT, 6 texels per cell: cell (x, y, z) at row y + ny * z, columns 6x .. 6x+5
// = scale of coefficients y, z, x then bias of y, z, x (with float band 1 or no BLKS: the
// volume's band1_scale and band1_bias in every cell). Both are read with texelFetch only
// (any sampler; NEAREST is what integer formats allow).
//
// Selection among volumes: pick the (up to 4) nearest the view on the CPU each frame, sorted by
// priority, highest first, ties by load order (formats/sampler.h kf_sampler_nearest), then walk
// them in the shader (GI_WALK4, at the end) and stop at the first whose box contains the
// offset point (the seed: "shader walks in order, stops on first intersection").
//
// SH layout: sh[c] is coefficient c (0, y, z, x) with RGB = bounce radiance and A = sky
// visibility (pipeline/bake/bake.h); world axes, +Y up.
#ifndef KILN_GI_SAMPLE_GLSL
#define KILN_GI_SAMPLE_GLSL

const float GI_SH_Y0 = 0.28209479177387814; // 1 / (2 sqrt(pi))
const float GI_SH_Y1 = 0.48860251190291992; // sqrt(3 / (4 pi))
const float GI_SH_A0 = 3.14159265358979324; // clamped cosine, band 0: pi
const float GI_SH_A1 = 2.09439510239319549; // band 1: 2 pi / 3

struct GiVolume {
	mat4 world_to_local;  // inverse of the box transform: the box becomes [-1,1]^3
	vec4 band1_scale[3];  // per band-1 coefficient (y, z, x), RGBA: value = bias + scale * t
	vec4 band1_bias[3];
	ivec4 dims;           // voxels per axis in xyz (layout 1: the atlas's texels); w unused
	ivec4 indirection;    // layout 1: indirection cells per axis in xyz, w = 1; layout 0: w = 0
	float inset;          // layout 1: the cells' grid is the box with inset cells cut from
	                      // each face (.kvol voxel mapping 1); 0: the cells span the box
};

// The point actually sampled: p pushed along the surface normal by offset metres, so
// receivers sample outside themselves instead of their own occluded voxels (the seed's
// normal offset). A zero normal gives p.
vec3 gi_offset_point(vec3 p, vec3 n, float offset)
{
	float l = length(n);
	return l > 0.0 ? p + n * (offset / l) : p;
}

// Flags of gi_offset_point_flags (formats/sampler.h KF_SAMPLE_*): GI_FLAG_CHARACTER turns the
// normal offset off, for characters and other dynamic receivers (the seed's G-buffer bit).
const uint GI_FLAG_CHARACTER = 1u;

vec3 gi_offset_point_flags(vec3 p, vec3 n, float offset, uint flags)
{
	return gi_offset_point(p, n, (flags & GI_FLAG_CHARACTER) != 0u ? 0.0 : offset);
}

// Local [-1,1]^3 coordinates of world point q in volume v; true when the box contains it.
bool gi_volume_local(GiVolume v, vec3 q, out vec3 local)
{
	local = (v.world_to_local * vec4(q, 1.0)).xyz;
	return all(lessThanEqual(abs(local), vec3(1.0 + 1e-6)));
}

// SH of volume v at local point u. Texture coordinate (u + 1) / 2 puts texel centres at
// local -1 + (2i + 1) / n (kiln's cell-centred mapping); CLAMP_TO_EDGE clamps the filter to
// the edge voxel centres, as the C sampler does. Band 1 is filtered as UNORM, then scaled:
// the min/max mapping is affine, so this equals filtering the decoded values.
void gi_sample_volume(GiVolume v, sampler3D sh0, sampler3D sh1, sampler3D sh2, sampler3D sh3,
	vec3 u, out vec4 sh[4])
{
	vec3 t = u * 0.5 + 0.5;
	sh[0] = textureLod(sh0, t, 0.0);
	sh[1] = v.band1_bias[0] + v.band1_scale[0] * textureLod(sh1, t, 0.0);
	sh[2] = v.band1_bias[1] + v.band1_scale[1] * textureLod(sh2, t, 0.0);
	sh[3] = v.band1_bias[2] + v.band1_scale[2] * textureLod(sh3, t, 0.0);
}

// SH of a layout-1 volume at local point u: the cell holding u (clamped into the cells' grid,
// the box less the inset: a point between it and the box's face reads the grid's face), its
// entry x | y << 10 | z << 20 | log2(k - 1) << 30, then the atlas texel coordinate
// offset + t (k - 1) with t the cell-local position in [0,1]: block samples sit on the
// cell's corners, so the 8 texels the hardware blends are all in this block (at t = 1 the
// texel beyond has weight 0), and the block's own scale and bias decode band 1.
void gi_sample_volume_indirect(GiVolume v, usampler3D ind, sampler2D blocks, sampler3D sh0,
	sampler3D sh1, sampler3D sh2, sampler3D sh3, vec3 u, out vec4 sh[4])
{
	vec3 nc = vec3(v.indirection.xyz);
	vec3 x = clamp(((u + 1.0) * 0.5 * nc - v.inset) * (nc / (nc - 2.0 * v.inset)), vec3(0.0), nc);
	ivec3 ci = min(ivec3(floor(x)), v.indirection.xyz - 1);
	vec3 t = x - vec3(ci);
	uint e = texelFetch(ind, ci, 0).r;
	float intervals = float(1u << (e >> 30u));
	vec3 off = vec3(float(e & 1023u), float((e >> 10u) & 1023u), float((e >> 20u) & 1023u));
	vec3 tc = (off + t * intervals + 0.5) / vec3(v.dims.xyz);
	ivec2 b = ivec2(6 * ci.x, ci.y + v.indirection.y * ci.z);
	sh[0] = textureLod(sh0, tc, 0.0);
	sh[1] = texelFetch(blocks, b + ivec2(3, 0), 0) + texelFetch(blocks, b, 0) * textureLod(sh1, tc, 0.0);
	sh[2] = texelFetch(blocks, b + ivec2(4, 0), 0) + texelFetch(blocks, b + ivec2(1, 0), 0) * textureLod(sh2, tc, 0.0);
	sh[3] = texelFetch(blocks, b + ivec2(5, 0), 0) + texelFetch(blocks, b + ivec2(2, 0), 0) * textureLod(sh3, tc, 0.0);
}

// The L1 reconstruction (all four channels) at unit normal n, E = sum_c A_c L_c Y_c(n), as
// it is: below zero where the light is more directional than L1 holds. The functions below
// are the runtime's rule (docs/engine.md, "Negative irradiance"): each term clamped at 0.
vec4 gi_irradiance4(vec4 sh[4], vec3 n)
{
	return GI_SH_A0 * GI_SH_Y0 * sh[0] +
		GI_SH_A1 * GI_SH_Y1 * (sh[1] * n.y + sh[2] * n.z + sh[3] * n.x);
}

// Irradiance of the bounce light (RGB) at unit normal n, each channel at least 0.
vec3 gi_bounce_irradiance(vec4 sh[4], vec3 n) { return max(gi_irradiance4(sh, n).rgb, vec3(0.0)); }

// The irradiance a white unit sky gives through the baked visibility (A), at least 0.
float gi_sky_visibility(vec4 sh[4], vec3 n) { return max(gi_irradiance4(sh, n).a, 0.0); }

// Irradiance that sky SH sky[c] (RGB radiance, same basis) gives through the baked sky
// visibility (A): the L1 product (S*V)_0 = Y0 (S.V), (S*V)_m = Y0 (S_0 V_m + S_m V_0), then
// the cosine convolution, each channel at least 0. A new sky needs no rebake.
vec3 gi_sky_irradiance(vec4 sh[4], vec3 sky[4], vec3 n)
{
	vec3 p0 = GI_SH_Y0 * (sky[0] * sh[0].a + sky[1] * sh[1].a + sky[2] * sh[2].a + sky[3] * sh[3].a);
	vec3 p1 = GI_SH_Y0 * (sky[0] * sh[1].a + sky[1] * sh[0].a);
	vec3 p2 = GI_SH_Y0 * (sky[0] * sh[2].a + sky[2] * sh[0].a);
	vec3 p3 = GI_SH_Y0 * (sky[0] * sh[3].a + sky[3] * sh[0].a);
	return max(GI_SH_A0 * GI_SH_Y0 * p0 + GI_SH_A1 * GI_SH_Y1 * (p1 * n.y + p2 * n.z + p3 * n.x),
		vec3(0.0));
}

// The sky turned by R (taking a world direction w to R w; a rotated sky needs neither a new
// EXR nor a rebake): band 0 as it is, the band-1 vector (x, y, z) = (sky[3], sky[1], sky[2])
// multiplied by R. formats/sky.h kp_sky_sh_rotate is the same; its R (kp_sky_yaw_matrix) is
// row-major where a GLSL mat3 is column-major: upload its transpose (or mat3(...) of its 9
// values, transposed).
void gi_sky_rotate(vec3 sky[4], mat3 R, out vec3 turned[4])
{
	turned[0] = sky[0];
	for (int ch = 0; ch < 3; ch++) {
		vec3 r = R * vec3(sky[3][ch], sky[1][ch], sky[2][ch]);
		turned[1][ch] = r.y;
		turned[2][ch] = r.z;
		turned[3][ch] = r.x;
	}
}

// What reaches the surface in total: bounce plus sky (what `kiln sample` prints as total).
vec3 gi_total_irradiance(vec4 sh[4], vec3 sky[4], vec3 n)
{
	return gi_bounce_irradiance(sh, n) + gi_sky_irradiance(sh, sky, n);
}

// Cubemap normalization (the seed's; Lazarov 2013's): a reflection probe's cubemap shows what
// its capture point sees, so at a receiver its texels are scaled by gi / E_probe(n): gi the
// receiver's total irradiance (gi_total_irradiance on its normal n), E_probe the irradiance of
// the probe's softened SH (index.json's reflection_probes[].sh, RGB, the same basis) on n,
// each channel at least GI_PROBE_FLOOR times the luminance of the probe's mean irradiance (no
// division by about zero where its SH is dark along n). A black probe scales by 1.
// formats/sampler.h kf_probe_scale is the same.
const float GI_PROBE_FLOOR = 0.0625;
vec3 gi_probe_scale(vec3 gi, vec3 probe[4], vec3 n)
{
	vec3 e = GI_SH_A0 * GI_SH_Y0 * probe[0] +
		GI_SH_A1 * GI_SH_Y1 * (probe[1] * n.y + probe[2] * n.z + probe[3] * n.x);
	float mean = dot(GI_SH_A0 * GI_SH_Y0 * probe[0], vec3(0.2126, 0.7152, 0.0722));
	if (!(mean > 0.0))
		return vec3(1.0);
	return gi / max(e, vec3(GI_PROBE_FLOOR * mean));
}

// A runtime fog's light from the GI (docs/engine.md section 7): the radiance the fog scatters
// per unit of its scattering coefficient at a point, fluence / 4 pi, from the volume's SH
// there: Y0 x band 0 for the bounce (Y0^2 = 1 / 4 pi), plus the sky's share, the A channel's
// band 0 (a white sky's fluence x Y0) times the sky's mean radiance (Y0 x its band 0), as
// the bake's fog nodes held it. The engine adds its direct lights. kf_fog_inscatter is the same.
vec3 gi_fog_inscatter(vec4 sh[4], vec3 sky[4])
{
	return GI_SH_Y0 * sh[0].rgb + GI_SH_Y0 * GI_SH_Y0 * sh[0].a * sky[0];
}

// The walk over the volumes an engine bound for the frame (formats/sampler.h
// kf_sampler_nearest picks up to 4 nearest the view and orders them, priority highest first):
// the first whose box contains point Q serves it. A macro, expanded with the engine's own
// arrays, so that every sampler is named by a constant index (indexing a sampler array by a
// variable needs shaderSampledImageArrayDynamicIndexing, which lavapipe and some mobile GPUs
// lack): VOL[] the GiVolume blocks, COUNT how many are bound, SH[4 v + c] the four SH textures
// of volume v, IND[v] and BLK[v] its indirection and block tables (bind 1-texel dummies for
// layout 0), LOCAL a vec3, OUT the vec4[4] SH, HIT an int set to -1 first and to the volume
// that served (or left -1). kf_sampler_sample_among is the same walk in C.
#define GI_WALK_TRY(V, VOL, COUNT, Q, SH, IND, BLK, LOCAL, OUT, HIT) \
	if (HIT < 0 && (V) < int(COUNT) && gi_volume_local(VOL[V], Q, LOCAL)) { \
		if (VOL[V].indirection.w == 1) \
			gi_sample_volume_indirect(VOL[V], IND[V], BLK[V], SH[4 * (V)], SH[4 * (V) + 1], \
				SH[4 * (V) + 2], SH[4 * (V) + 3], LOCAL, OUT); \
		else \
			gi_sample_volume(VOL[V], SH[4 * (V)], SH[4 * (V) + 1], SH[4 * (V) + 2], SH[4 * (V) + 3], \
				LOCAL, OUT); \
		HIT = (V); \
	}
#define GI_WALK4(VOL, COUNT, Q, SH, IND, BLK, LOCAL, OUT, HIT) \
	GI_WALK_TRY(0, VOL, COUNT, Q, SH, IND, BLK, LOCAL, OUT, HIT) \
	GI_WALK_TRY(1, VOL, COUNT, Q, SH, IND, BLK, LOCAL, OUT, HIT) \
	GI_WALK_TRY(2, VOL, COUNT, Q, SH, IND, BLK, LOCAL, OUT, HIT) \
	GI_WALK_TRY(3, VOL, COUNT, Q, SH, IND, BLK, LOCAL, OUT, HIT)

#endif
