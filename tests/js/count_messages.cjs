// Read an MCAP file with the TypeScript reader @mcap/core, twice: linearly (McapStreamReader,
// every record, CRCs validated) and through the summary and index (McapIndexedReader).
// Prints one JSON object: message counts per channel topic from each, header, metadata names and
// attachment names. Used by tests/test_traces_js.py.
"use strict";
const fs = require("fs");
const { McapStreamReader, McapIndexedReader } = require("@mcap/core");
const fzstd = require("fzstd");

const decompressHandlers = {
  zstd: (buffer, decompressedSize) => fzstd.decompress(buffer, new Uint8Array(Number(decompressedSize))),
};

async function main() {
  const path = process.argv[2];
  const data = fs.readFileSync(path);
  const out = { stream: {}, indexed: {}, header: null, metadata: [], attachments: [], chunks: 0 };

  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  const topics = new Map();
  let record;
  while ((record = stream.nextRecord()) !== undefined) {
    if (record.type === "Header") out.header = { profile: record.profile, library: record.library };
    else if (record.type === "Channel") topics.set(record.id, record.topic);
    else if (record.type === "Message") {
      const t = topics.get(record.channelId);
      out.stream[t] = (out.stream[t] || 0) + 1;
    } else if (record.type === "Metadata") out.metadata.push(record.name);
    else if (record.type === "Attachment") out.attachments.push(record.name);
  }
  if (!stream.done()) throw new Error("stream reader did not reach the end of the file");

  const fh = await fs.promises.open(path, "r");
  const readable = {
    size: async () => BigInt((await fh.stat()).size),
    read: async (offset, size) => {
      const buf = Buffer.alloc(Number(size));
      await fh.read(buf, 0, Number(size), Number(offset));
      return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
    },
  };
  const indexed = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  out.chunks = indexed.chunkIndexes.length;
  for await (const msg of indexed.readMessages()) {
    const t = indexed.channelsById.get(msg.channelId).topic;
    out.indexed[t] = (out.indexed[t] || 0) + 1;
    JSON.parse(new TextDecoder().decode(msg.data)); // every message is JSON
  }
  await fh.close();
  process.stdout.write(JSON.stringify(out) + "\n");
}

main().catch((err) => {
  process.stderr.write(`count_messages: ${err && err.message ? err.message : err}\n`);
  process.exit(1);
});
