/* scenecache.h - what reading a scene file gives the flattener, kept between builds
 * (kp_world_options.scene_cache), so that an edit does not parse every glTF of the world again.
 *
 * One file a scene, named by the SHA-256 of the salt, the scene's absolute path and the root its
 * files must stay in (empty when they may leave it). It holds the stamp the scene file had
 * before it was read, the buffers and images it read (resolved), and the stat of each through
 * every path it was opened by (so a link pointed elsewhere is a change), and is trusted only
 * while all of them still stat the same (size, mtime, ctime, inode): a file that changed since
 * has a new ctime. The scene's summary follows: the SHA-256 of its bytes; per mesh its name, bounds,
 * content hash and triangle count; its nodes whole (names, paths, parents, transforms, mesh,
 * light and camera indices, GPU instances, kiln extras); its lights, cameras, warnings and
 * ignored extensions. A CRC-32C of everything before it ends the file:
 *   "kiln-scene 1\n" and 3 zero bytes; the 32-byte salt; strings (u32 length, bytes; a NULL
 *   string is length 0xffffffff) and little-endian integers and IEEE doubles and floats as
 *   this machine writes them (the cache is this machine's).
 * A damaged, truncated or foreign entry is a miss, never an error. */
#ifndef KILN_SCENECACHE_H
#define KILN_SCENECACHE_H

#include "pipeline/world/world.h"

/* Stamps path (its stat, and the time now as read_ns) into *st; 0, or -1 (st->ok false) when
 * it cannot be stat'ed or is not a regular file. */
int kp_file_stamp_take(const char *path, kp_file_stamp *st);

/* Looks scene file f (f->abs, f->root_limited with root) up in dir: 1 when its entry holds,
 * f->scene then a summary (f->summary set), f->hash, f->mesh_hashes and f->mesh_tris filled;
 * 0 when there is none or it does not hold (f untouched); -1 with err when out of memory. */
int kp_scene_cache_get(const char *dir, const kp_hash *salt, const char *root, kp_file *f,
	kf_error *err);

/* Removes abs's entry from dir (one found not to hold what its scene now holds). */
void kp_scene_cache_drop(const char *dir, const kp_hash *salt, const char *abs, const char *root);

/* kp_world_scene_cache_save's work, with its settings: dir, salt, settle_ns (0 =
 * KP_SCENE_SETTLE_NS, at least KP_SCENE_SETTLE_MIN_NS). */
int kp_scene_cache_save(const kp_world *w, const char *dir, const kp_hash *salt, int64_t settle_ns,
	kf_error *err);

#endif
