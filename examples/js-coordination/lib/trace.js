// The trace format ostlab-trace/1 (spec/TRACE.md R1201-R1209), written with @mcap/core and
// chunks compressed with zstd (@foxglove/wasm-zstd).
'use strict';

const fs = require('fs');
const path = require('path');
const zlib = require('zlib');
const { McapWriter } = require('@mcap/core');
const zstd = require('@foxglove/wasm-zstd');
const { mutant } = require('./mutant');

const FORMAT = 'ostlab-trace/1';
const STEP_NS = 100000000n; // R1203
const CHUNK_SIZE = 256 * 1024; // R1206
const TOPICS = ['keyframe', 'message_delivered', 'fsa', 'object', 'message_sent', 'decision', 'schedule', 'summary', 'fault'];
const FOXGLOVE = [['/foxglove/scene', 'foxglove.SceneUpdate'], ['/foxglove/log', 'foxglove.Log']];
const SCHEMA_DIR = path.join(__dirname, '..', '..', '..', 'spec', 'schemas');

/** R004: canonical JSON: keys sorted, no whitespace, ASCII (non-ASCII escaped as Python's json does). */
function canonical(v) {
  if (v === null || typeof v !== 'object') {
    return JSON.stringify(v).replace(/[\u007f-\uffff]/g, (c) => `\\u${c.charCodeAt(0).toString(16).padStart(4, '0')}`);
  }
  if (Array.isArray(v)) return `[${v.map(canonical).join(',')}]`;
  return `{${Object.keys(v).sort().map((k) => `${canonical(k)}:${canonical(v[k])}`).join(',')}}`;
}

/** A seekable-less writable over a file descriptor (MCAP needs only write and position). */
class FileWritable {
  constructor(file) { this.fd = fs.openSync(file, 'w'); this.pos = 0n; }
  position() { return this.pos; }
  async write(buffer) {
    let off = 0;
    while (off < buffer.length) off += fs.writeSync(this.fd, buffer, off, buffer.length - off);
    this.pos += BigInt(buffer.length);
  }
  close() { fs.closeSync(this.fd); }
}

/** R1201-R1208: write the events of one run as a trace at `file`. */
async function writeTrace(file, { runConfig, scenario, keyframeInterval, events, summary }) {
  await zstd.isLoaded;
  const out = new FileWritable(file);
  const writer = new McapWriter({
    writable: out,
    chunkSize: CHUNK_SIZE,
    startChannelId: 1,
    compressChunk: mutant('trace-uncompressed') ? undefined
      : (data) => ({ compression: 'zstd', compressedData: zstd.compress(data, 3) }),
  });
  await writer.start({ profile: FORMAT, library: FORMAT }); // R1202: the library string is the format
  const text = canonical(runConfig);
  await writer.addMetadata({
    name: 'ostlab.run',
    metadata: new Map([
      ['format', FORMAT],
      ['run_config', text],
      ['run_config_crc32', (zlib.crc32 ? zlib.crc32(Buffer.from(text)) : crc32(Buffer.from(text))).toString(16).padStart(8, '0')],
      ['keyframe_interval', String(keyframeInterval)],
      ['step_ns', String(STEP_NS)],
    ]),
  });
  await writer.addAttachment({
    name: 'scenario.json', mediaType: 'application/json', logTime: 0n, createTime: 0n,
    data: Buffer.from(canonical(scenario)),
  });
  const channels = new Map();
  const register = async (topic, schemaName, file) => {
    const schemaId = await writer.registerSchema({ name: schemaName, encoding: 'jsonschema', data: fs.readFileSync(path.join(SCHEMA_DIR, file)) });
    channels.set(topic, await writer.registerChannel({ topic, messageEncoding: 'json', schemaId, metadata: new Map() }));
  };
  for (const t of TOPICS) await register(t, `ostlab.${t}`, `${t}.json`);
  for (const [t, name] of FOXGLOVE) await register(t, name, `${name}.json`);
  let seq = 0;
  for (const [topic, step, record] of events) {
    if (mutant('trace-summary-missing') && topic === 'summary') continue;
    const time = BigInt(step) * STEP_NS;
    await writer.addMessage({ channelId: channels.get(topic), sequence: seq, logTime: time, publishTime: time, data: Buffer.from(canonical(record)) });
    seq = (seq + 1) % 4294967296;
  }
  if (summary) await writer.addMetadata({ name: 'ostlab.summary', metadata: new Map([['summary', canonical(summary)]]) });
  await writer.end();
  out.close();
}

// CRC-32 for node versions whose zlib has no crc32 (added in node 20.15 / 22.2).
let TABLE = null;
function crc32(buf) {
  if (TABLE === null) {
    TABLE = new Uint32Array(256);
    for (let n = 0; n < 256; n++) {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      TABLE[n] = c >>> 0;
    }
  }
  let c = 0xffffffff;
  for (const b of buf) c = TABLE[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

module.exports = { writeTrace, canonical, FORMAT };
