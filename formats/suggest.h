/* suggest.h - "did you mean": the known name an unknown one most likely meant, for the
 * unknown-key errors of manifests (formats/manifest.c) and of glTF node extras
 * (formats/gltf.cpp). */
#ifndef KILN_SUGGEST_H
#define KILN_SUGGEST_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Optimal-string-alignment distance (Damerau-Levenshtein with adjacent transpositions), the
 * usual typo model: "layesr" is one step from "layers". Strings over 64 bytes are 64 apart
 * from everything. */
int kf_osa_distance(const char *a, const char *b);

/* The nearest of known[0..n) within distance 2, else one that key is a prefix of or that is
 * a prefix of key (at least 3 characters shared), else NULL. */
const char *kf_suggest(const char *key, const char *const *known, size_t n);

#ifdef __cplusplus
}
#endif
#endif
