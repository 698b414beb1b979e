// Foxglove's own TypeScript MCAP reader (@mcap/core) on one file: message counts per topic and the schemas,
// as JSON on stdout; an error message and exit 1 where it refuses the file. Used by test_bags_crash.py.
const { McapIndexedReader } = require("@mcap/core");
const fs = require("fs/promises");

async function main() {
  const fh = await fs.open(process.argv[2], "r");
  const readable = {
    size: async () => BigInt((await fh.stat()).size),
    read: async (offset, length) => {
      const buf = Buffer.alloc(Number(length));
      await fh.read(buf, 0, Number(length), Number(offset));
      return new Uint8Array(buf.buffer, buf.byteOffset, buf.length);
    },
  };
  const reader = await McapIndexedReader.Initialize({ readable });
  const counts = {};
  for await (const msg of reader.readMessages()) {
    const topic = reader.channelsById.get(msg.channelId).topic;
    counts[topic] = (counts[topic] || 0) + 1;
  }
  const schemas = {};
  for (const s of reader.schemasById.values()) schemas[s.name] = [s.encoding, s.data.length];
  console.log(JSON.stringify({ counts, schemas }));
  await fh.close();
}

main().catch((e) => {
  console.error(String(e));
  process.exit(1);
});
