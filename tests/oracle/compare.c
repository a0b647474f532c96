/* compare.c - the oracle metric (compare.h). */
#include "compare.h"

#include <math.h>

const char *const kp_compare_label[KP_CMP_COUNT] = {"RGB band 0", "RGB band 1", "A band 0", "A band 1"};

void kp_compare_sh(const float *kiln, const float *ora, const float *se, uint32_t n, kp_compare *out)
{
	double err2[KP_CMP_COUNT] = {0}, ref2[KP_CMP_COUNT] = {0}, noise2[KP_CMP_COUNT] = {0};
	for (uint32_t p = 0; p < n; p++)
		for (int coef = 0; coef < 4; coef++)
			for (int ch = 0; ch < 4; ch++) {
				uint64_t i = (uint64_t)p * 16 + (uint64_t)coef * 4 + (uint64_t)ch;
				int k = (ch == 3 ? KP_CMP_A0 : KP_CMP_RGB0) + (coef > 0);
				double d = (double)kiln[i] - ora[i];
				err2[k] += d * d;
				ref2[k] += (double)ora[i] * ora[i];
				if (se)
					noise2[k] += (double)se[i] * se[i];
			}
	for (int k = 0; k < KP_CMP_COUNT; k++) {
		out->rel[k] = ref2[k] > 0 ? sqrt(err2[k] / ref2[k]) : INFINITY;
		out->noise[k] = ref2[k] > 0 ? sqrt(noise2[k] / ref2[k]) : INFINITY;
	}
}
