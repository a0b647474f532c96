// check.mjs - every KTX2 file kiln wrote under OUT, read by ktx-parse (npm; a KTX 2.0 reader
// and writer kiln does not share code with) and checked against index.json: the header, the
// Basic Data Format Descriptor, the key/value data, the level's size; and written back by
// ktx-parse byte for byte the same (its writer lays a file out as the specification does).
// node check.mjs NPM_PREFIX OUT WAD...  (tests/ktx_parse.sh)
import { createRequire } from 'node:module';
import { readFileSync } from 'node:fs';
import { pathToFileURL } from 'node:url';

const [prefix, out, ...wads] = process.argv.slice(2);
const { read, write } = await import(pathToFileURL(createRequire(prefix + '/').resolve('ktx-parse')));

// vkFormat: [texel bytes, channels, kind]
const formats = {
	37: [4, 4, 'unorm'],  // R8G8B8A8_UNORM
	97: [8, 4, 'sfloat'], // R16G16B16A16_SFLOAT
	98: [4, 1, 'uint'],   // R32_UINT
	109: [16, 4, 'sfloat'], // R32G32B32A32_SFLOAT
};
const text = (v) => (typeof v === 'string' ? v : new TextDecoder().decode(v)).replace(/\0$/, '');
let files = 0, failures = 0;
const fail = (f, what) => { failures++; console.error(`FAIL: ${f}: ${what}`); };

for (const wad of wads) {
	const index = JSON.parse(readFileSync(`${out}/${wad}/index.json`, 'utf8'));
	for (const vol of index.volumes) {
		for (const t of vol.textures) {
			const path = `${out}/${wad}/${t.file}`;
			const bytes = new Uint8Array(readFileSync(path));
			let c;
			try {
				c = read(bytes);
			} catch (e) {
				fail(path, `ktx-parse: ${e.message}`);
				continue;
			}
			files++;
			const [texel, channels, kind] = formats[c.vkFormat] ?? [];
			if (!texel) { fail(path, `vkFormat ${c.vkFormat}`); continue; }
			if (c.vkFormat !== t.vk_format) fail(path, `vkFormat ${c.vkFormat}, index.json ${t.vk_format}`);
			const dims = t.type === '2d' ? [c.pixelWidth, c.pixelHeight] : [c.pixelWidth, c.pixelHeight, c.pixelDepth];
			if (JSON.stringify(dims) !== JSON.stringify(t.dims)) fail(path, `size ${dims}, index.json ${t.dims}`);
			if (t.type === '2d' && c.pixelDepth !== 0) fail(path, `a 2D texture with pixelDepth ${c.pixelDepth}`);
			if (c.typeSize !== texel / channels) fail(path, `typeSize ${c.typeSize}`);
			if (c.layerCount !== 0 || c.faceCount !== 1 || c.levelCount !== 1 || c.supercompressionScheme !== 0)
				fail(path, 'layers, faces, levels or supercompression');
			const n = c.pixelWidth * c.pixelHeight * Math.max(c.pixelDepth, 1);
			const lv = c.levels[0];
			if (lv.levelData.byteLength !== n * texel || lv.uncompressedByteLength !== n * texel)
				fail(path, `level of ${lv.levelData.byteLength} bytes for ${n} texels`);
			const d = c.dataFormatDescriptor[0];
			if (d.vendorId !== 0 || d.descriptorType !== 0 || d.versionNumber !== 2 || d.colorModel !== 1 ||
				d.colorPrimaries !== 1 || d.transferFunction !== 1 || d.bytesPlane[0] !== texel)
				fail(path, `DFD ${JSON.stringify(d)}`);
			if (d.samples.length !== channels) fail(path, `${d.samples.length} DFD samples`);
			const ids = [0, 1, 2, 15];
			d.samples.forEach((s, i) => {
				const bits = 8 * texel / channels;
				const flags = kind === 'sfloat' ? 0xc0 : 0;
				const [lo, hi] = kind === 'sfloat' ? [-1082130432, 1065353216] : kind === 'uint' ? [0, 1] : [0, 255];
				if (s.bitOffset !== i * bits || s.bitLength !== bits - 1 || s.channelType !== (ids[i] | flags) ||
					s.sampleLower !== lo || s.sampleUpper !== hi)
					fail(path, `DFD sample ${i}: ${JSON.stringify(s)}`);
			});
			const kv = Object.fromEntries(Object.entries(c.keyValue).map(([k, v]) => [k, text(v)]));
			if (!kv.KTXwriter?.startsWith('kiln ')) fail(path, `KTXwriter '${kv.KTXwriter}'`);
			if (t.role.startsWith('sh')) {
				if (kv['kiln.coefficient'] !== t.role.slice(2)) fail(path, `kiln.coefficient '${kv['kiln.coefficient']}'`);
				if ((kind === 'unorm') !== ('kiln.scale' in kv && 'kiln.bias' in kv)) fail(path, 'kiln.scale/bias');
			} else if (kv['kiln.role'] !== t.role) {
				fail(path, `kiln.role '${kv['kiln.role']}'`);
			}
			const again = write(c, { keepWriter: true });
			if (again.length !== bytes.length || again.some((x, i) => x !== bytes[i]))
				fail(path, `ktx-parse writes it back as ${again.length} different bytes (of ${bytes.length})`);
		}
	}
}
console.log(`ktx-parse: ${files} files read, ${failures} failures`);
process.exit(failures || files === 0 ? 1 : 0);
