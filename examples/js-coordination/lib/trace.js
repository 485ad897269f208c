// The trace format ostlab-trace/2 (spec/TRACE.md R1201-R1209, R1266-R1268: the events, no pictures), written record by record with
// @mcap/core's record and chunk builders, chunks compressed with zstd (@foxglove/wasm-zstd).
// (@mcap/core's McapWriter writes a channel's record only with the channel's first message;
// R1204 wants every channel registered in the first chunk before any message, so the file's
// layout is ours: header, run metadata, scenario attachment, chunks (the first one opening with
// every schema and channel), summary metadata, data end, summary section, footer.)
'use strict';

const fs = require('fs');
const path = require('path');
const { McapRecordBuilder, McapChunkBuilder, McapConstants } = requireInstalled('@mcap/core');
const zstd = requireInstalled('@foxglove/wasm-zstd');
const { mutant } = require('./mutant');

/** A package of package.json, or one line on stderr saying how to install it (no stack trace). */
function requireInstalled(name) {
  try {
    return require(name);
  } catch (err) {
    if (!err || err.code !== 'MODULE_NOT_FOUND' || !String(err.message).includes(name)) throw err;
    process.stderr.write(`Error: Cannot find module '${name}': run \`npm ci\` in ${path.resolve(__dirname, '..')}\n`);
    process.exit(1);
  }
  return undefined;
}

const FORMAT = 'ostlab-trace/2';
const STEP_NS = 100000000n; // R1203
const CHUNK_SIZE = 256 * 1024; // R1206
// SPEC.md R1101, TRACE.md R1204: the event channels in registration order (the mutant: fault before summary).
const TOPICS = mutant('trace-fault-before-summary')
  ? ['keyframe', 'message_delivered', 'fsa', 'object', 'message_sent', 'decision', 'schedule', 'fault', 'summary']
  : ['keyframe', 'message_delivered', 'fsa', 'object', 'message_sent', 'decision', 'schedule', 'summary', 'fault'];
const FOXGLOVE = []; // R1266: a /2 trace records no pictures (ostlab export foxglove derives them)
// A copy of spec/schemas (tests/test_packaging.py keeps it identical), so the example runs copied anywhere.
const SCHEMA_DIR = path.join(__dirname, '..', 'schemas');
const { Opcode } = McapConstants;

/** R004: canonical JSON: keys sorted, no whitespace, ASCII (non-ASCII escaped as Python's json does). */
function canonical(v) {
  if (v === null || typeof v !== 'object') {
    return JSON.stringify(v).replace(/[\u007f-\uffff]/g, (c) => `\\u${c.charCodeAt(0).toString(16).padStart(4, '0')}`);
  }
  if (Array.isArray(v)) return `[${v.map(canonical).join(',')}]`;
  return `{${Object.keys(v).sort().map((k) => `${canonical(k)}:${canonical(v[k])}`).join(',')}}`;
}

// CRC-32 (IEEE), incremental: crc32(buf, crc32(prev)) continues a running value.
const TABLE = new Uint32Array(256);
for (let n = 0; n < 256; n++) {
  let c = n;
  for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
  TABLE[n] = c >>> 0;
}
function crc32(buf, prev = 0) {
  let c = (prev ^ 0xffffffff) >>> 0;
  for (let i = 0; i < buf.length; i++) c = TABLE[(c ^ buf[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

/** R1201-R1208: write the events of one run as a trace at `file`. */
async function writeTrace(file, { runConfig, scenario, keyframeInterval, events, summary }) {
  await zstd.isLoaded;
  const fd = fs.openSync(file, 'w');
  let pos = 0n;
  let dataCrc = 0;
  const rb = new McapRecordBuilder();
  // Write what the builder holds; `data` says whether it belongs to the data section's CRC.
  const flush = (data = true) => {
    const buf = rb.buffer;
    let off = 0;
    while (off < buf.length) off += fs.writeSync(fd, buf, off, buf.length - off);
    if (data) dataCrc = crc32(buf, dataCrc);
    pos += BigInt(buf.length);
    rb.reset();
  };
  const metadataIndexes = [];
  const attachmentIndexes = [];
  const chunkIndexes = [];
  const stats = { messageCount: 0n, schemaCount: 0, channelCount: 0, attachmentCount: 0, metadataCount: 0, chunkCount: 0,
    messageStartTime: 0n, messageEndTime: 0n, channelMessageCounts: new Map() };

  rb.writeMagic();
  rb.writeHeader({ profile: FORMAT, library: FORMAT }); // R1202: the library string is the format
  flush();
  const addMetadata = (name, metadata) => {
    const offset = pos;
    const length = rb.writeMetadata({ name, metadata });
    metadataIndexes.push({ offset, length, name });
    stats.metadataCount += 1;
    flush();
  };
  const text = canonical(runConfig);
  addMetadata('ostlab.run', new Map([ // R1205
    ['format', FORMAT],
    ['run_config', text],
    ['run_config_crc32', crc32(Buffer.from(text)).toString(16).padStart(8, '0')],
    ['keyframe_interval', String(keyframeInterval)],
    ['step_ns', String(STEP_NS)],
  ]));
  const scenarioBytes = Buffer.from(canonical(scenario));
  const attachment = { name: 'scenario.json', mediaType: 'application/json', logTime: 0n, createTime: 0n, data: scenarioBytes };
  const aOffset = pos;
  const aLength = rb.writeAttachment(attachment);
  attachmentIndexes.push({ offset: aOffset, length: aLength, logTime: 0n, createTime: 0n, dataSize: BigInt(scenarioBytes.length), name: 'scenario.json', mediaType: 'application/json' });
  stats.attachmentCount += 1;
  flush();

  // R1204: schemas and channels of every topic, ids 1, 2, ..., at the head of the first chunk.
  const schemas = [];
  const channels = [];
  const channelOf = new Map();
  [...TOPICS.map((t) => [t, `ostlab.${t}`, `${t}.json`]), ...FOXGLOVE.map(([t, n]) => [t, n, `${n}.json`])].forEach(([topic, name, f], k) => {
    schemas.push({ id: k + 1, name, encoding: 'jsonschema', data: fs.readFileSync(path.join(SCHEMA_DIR, f)) });
    channels.push({ id: k + 1, topic, messageEncoding: 'json', schemaId: k + 1, metadata: new Map() });
    channelOf.set(topic, k + 1);
  });
  stats.schemaCount = schemas.length;
  stats.channelCount = channels.length;
  let chunk = new McapChunkBuilder({ useMessageIndex: true });
  for (const s of schemas) chunk.addSchema(s);
  for (const c of channels) chunk.addChannel(c);

  const closeChunk = () => { // R1206: compressed, with its CRC, written at once, message indexes after it
    if (chunk.numMessages === 0) return;
    const data = chunk.buffer;
    // Equivalent mutant trace-uncompressed (mutants.json): a trace is judged by what it decodes to, and a
    // reader accepts uncompressed chunks (CONFORMANCE.md R1838), so this is what a writer without zstd writes.
    const plain = mutant('trace-uncompressed');
    const compressed = plain ? data : zstd.compress(data, 3);
    const record = { messageStartTime: chunk.messageStartTime, messageEndTime: chunk.messageEndTime, uncompressedSize: BigInt(data.length),
      uncompressedCrc: crc32(data), compression: plain ? '' : 'zstd', records: compressed };
    const chunkStartOffset = pos;
    const chunkLength = rb.writeChunk(record);
    flush();
    const messageIndexOffsets = new Map();
    const indexStart = pos;
    let messageIndexLength = 0n;
    for (const idx of chunk.indices) {
      messageIndexOffsets.set(idx.channelId, indexStart + messageIndexLength);
      messageIndexLength += rb.writeMessageIndex(idx);
    }
    flush();
    chunkIndexes.push({ messageStartTime: record.messageStartTime, messageEndTime: record.messageEndTime, chunkStartOffset, chunkLength,
      messageIndexOffsets, messageIndexLength, compression: record.compression, compressedSize: BigInt(compressed.byteLength),
      uncompressedSize: record.uncompressedSize });
    stats.chunkCount += 1;
    chunk = new McapChunkBuilder({ useMessageIndex: true });
  };

  let seq = 0;
  for (const [topic, step, record] of events) {
    if (mutant('trace-summary-missing') && topic === 'summary') continue;
    const time = BigInt(step) * STEP_NS;
    const id = channelOf.get(topic);
    chunk.addMessage({ channelId: id, sequence: seq, logTime: time, publishTime: time, data: Buffer.from(canonical(record)) });
    if (stats.messageCount === 0n || time < stats.messageStartTime) stats.messageStartTime = time;
    if (stats.messageCount === 0n || time > stats.messageEndTime) stats.messageEndTime = time;
    stats.messageCount += 1n;
    stats.channelMessageCounts.set(id, (stats.channelMessageCounts.get(id) || 0n) + 1n);
    seq = (seq + 1) % 4294967296;
    if (chunk.byteLength > CHUNK_SIZE) closeChunk();
  }
  closeChunk();
  if (summary) addMetadata('ostlab.summary', new Map([['summary', canonical(summary)]])); // R1207
  rb.writeDataEnd({ dataSectionCrc: dataCrc });
  flush(false);

  // The summary section: schemas, channels, statistics, indexes, then the summary offsets.
  const summaryStart = pos;
  let summaryCrc = 0;
  const offsets = [];
  const group = (opcode, write) => {
    const start = pos;
    let length = 0n;
    write((n) => { length += n; });
    summaryCrc = crc32(rb.buffer, summaryCrc);
    flush(false);
    if (length > 0n) offsets.push({ groupOpcode: opcode, groupStart: start, groupLength: length });
  };
  group(Opcode.SCHEMA, (add) => { for (const s of schemas) add(rb.writeSchema(s)); });
  group(Opcode.CHANNEL, (add) => { for (const c of channels) add(rb.writeChannel(c)); });
  group(Opcode.STATISTICS, (add) => add(rb.writeStatistics(stats)));
  group(Opcode.METADATA_INDEX, (add) => { for (const m of metadataIndexes) add(rb.writeMetadataIndex(m)); });
  group(Opcode.ATTACHMENT_INDEX, (add) => { for (const a of attachmentIndexes) add(rb.writeAttachmentIndex(a)); });
  group(Opcode.CHUNK_INDEX, (add) => { for (const c of chunkIndexes) add(rb.writeChunkIndex(c)); });
  const summaryOffsetStart = pos;
  for (const o of offsets) rb.writeSummaryOffset(o);
  summaryCrc = crc32(rb.buffer, summaryCrc);
  flush(false);
  const head = Buffer.alloc(1 + 8 + 8 + 8);
  head.writeUInt8(Opcode.FOOTER, 0);
  head.writeBigUInt64LE(20n, 1);
  head.writeBigUInt64LE(summaryStart, 9);
  head.writeBigUInt64LE(summaryOffsetStart, 17);
  summaryCrc = crc32(head, summaryCrc);
  rb.writeFooter({ summaryStart, summaryOffsetStart, summaryCrc });
  rb.writeMagic();
  flush(false);
  fs.closeSync(fd);
}

module.exports = { writeTrace, canonical, crc32, FORMAT };
