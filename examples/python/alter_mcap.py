#!/usr/bin/env python3
"""Copy a saarti MCAP file with one `foxglove.SceneUpdate` message altered (a field of its first line
renamed), for the test that check_mcap.py catches what Foxglove could not draw.

    python alter_mcap.py IN.mcap OUT.mcap
"""

import json
import sys

from mcap.reader import make_reader
from mcap.writer import Writer


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    with open(sys.argv[1], "rb") as f, open(sys.argv[2], "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(out)
        writer.start(profile="", library="alter_mcap")
        schema_ids = {}
        for sid, schema in sorted(summary.schemas.items()):
            schema_ids[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
        channel_ids = {}
        for cid, channel in sorted(summary.channels.items()):
            channel_ids[cid] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_ids.get(channel.schema_id, 0), channel.metadata
            )
        altered = False
        for _, channel, message in reader.iter_messages():
            data = message.data
            if channel.topic == "/saarti/scene" and not altered:
                value = json.loads(data)
                for entity in value["entities"]:
                    if entity["lines"]:
                        line = entity["lines"][0]
                        line["thicknes"] = line.pop("thickness")
                        altered = True
                        break
                data = json.dumps(value).encode()
            writer.add_message(
                channel_ids[message.channel_id], message.log_time, data, message.publish_time, message.sequence
            )
        writer.finish()
    return 0 if altered else 1


if __name__ == "__main__":
    sys.exit(main())
