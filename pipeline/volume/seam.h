/* seam.h - makes variable-resolution blocks agree where they meet.
 *
 * Each block holds its cell's boundary samples, so two neighbouring cells both hold the
 * shared face: at different block sizes their bilinear interpolations across that face
 * differ and the lighting jumps at the cell boundary (the seed's "before fixup" picture).
 * The fixup makes every shared boundary one function: for each boundary entity, corners
 * first, then edges, then faces (so a face's rim is already settled when the face is done),
 * the coarsest block among the cells sharing it decides the space of functions there; the
 * values at its sample positions are the average of every sharer's sample at that position
 * (block edges of 1, 2, 4, 8 intervals nest, so every sharer has a sample there), and every
 * sharer's samples on the entity are set to the multilinear interpolation of those. This is
 * the "finer face = coarser face's interpolation" solution, made consistent at edges and
 * corners by the ordering instead of the seed's iterated joint solve; it is exact, so
 * interpolation agrees across every face up to float rounding. */
#ifndef KILN_SEAM_H
#define KILN_SEAM_H

#include <stdint.h>

#include "pipeline/volume/varres.h"

/* Fixes the seams of an atlas-sized SH array (16 floats per atlas texel, bake layout) laid
 * out by vr. Returns the number of samples changed by more than 1e-6 relative. */
uint64_t kp_seam_fixup(const kp_varres *vr, float *sh_atlas);

/* Largest |difference| of the 16 SH floats between the two sides of every shared cell face,
 * probing each face on a grid of (probes + 1)^2 points (both blocks interpolated at the same
 * face point): 0 when the seams agree. */
double kp_seam_max_jump(const kp_varres *vr, const float *sh_atlas, uint32_t probes);

#endif
