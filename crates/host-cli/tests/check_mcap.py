#!/usr/bin/env python3
"""Independent check of zeroslack MCAP logs with the Python `mcap`, `mcap-protobuf-support` and
`jsonschema` packages.

Reads every message of each file given. A JSON message is decoded and validated against its
channel's `jsonschema` schema; a protobuf message (Foxglove's own types) is decoded with the
`protobuf` schema its channel carries, which must be a `foxglove.*` type. Exits 1 on the first file with a problem, printing the file,
topic, message index and the validation error.

Usage: check_mcap.py [--partial] FILE.mcap...

--partial: the files may lack their summary and end (a killed run's `.partial` file); they
are read with the non-seeking reader up to their last complete record.
"""

import json
import sys
from collections import Counter

import jsonschema
from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


def check(path: str, partial: bool) -> str | None:
    validators: dict[int, jsonschema.protocols.Validator] = {}
    protobuf = DecoderFactory()
    counts: Counter[str] = Counter()
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True) if partial else make_reader(f)
        messages = reader.iter_messages(log_time_order=False)
        while True:
            try:
                schema, channel, message = next(messages)
            except StopIteration:
                break
            except Exception as e:  # a killed run's file ends in a cut-off record
                if partial:
                    break
                return f"{path}: cannot read: {e!r}"
            topic = channel.topic
            if schema is not None and schema.encoding == "protobuf":
                problem = check_protobuf(protobuf, schema, channel, message)
                if problem:
                    return f"{path}: {topic} message {counts[topic]}: {problem}"
                counts[topic] += 1
                continue
            if schema is None or schema.encoding != "jsonschema":
                return f"{path}: {topic}: no jsonschema schema"
            if channel.message_encoding != "json":
                return f"{path}: {topic}: encoding {channel.message_encoding!r}, expected json"
            if channel.id not in validators:
                schema_json = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(schema_json)
                cls.check_schema(schema_json)
                validators[channel.id] = cls(schema_json)
            try:
                doc = json.loads(message.data)
            except ValueError as e:
                return f"{path}: {topic} message {counts[topic]}: not JSON: {e}"
            validator = validators[channel.id]
            if not validator.is_valid(doc):
                errors = sorted(validator.iter_errors(doc), key=lambda e: e.path)
                where = "/".join(str(p) for p in errors[0].absolute_path)
                return (
                    f"{path}: {topic} message {counts[topic]} at {message.log_time} ns: "
                    f"{where}: {errors[0].message}"
                )
            counts[topic] += 1
    if not counts:
        return f"{path}: no messages"
    total = sum(counts.values())
    summary = ", ".join(f"{t} {n}" for t, n in sorted(counts.items()))
    print(f"{path}: {total} messages valid against their schemas ({summary})")
    return None


def check_protobuf(factory: DecoderFactory, schema, channel, message) -> str | None:
    """Decodes one protobuf message of a Foxglove channel; returns the problem, if any."""
    if not schema.name.startswith("foxglove."):
        return f"protobuf schema {schema.name!r} is not a Foxglove type"
    if channel.message_encoding != "protobuf":
        return f"encoding {channel.message_encoding!r}, expected protobuf"
    decoder = factory.decoder_for("protobuf", schema)
    if decoder is None:
        return "no protobuf decoder for its schema"
    try:
        decoded = decoder(message.data)
    except Exception as e:  # a message that does not parse as its type
        return f"does not decode as {schema.name}: {e!r}"
    if decoded.DESCRIPTOR.full_name != schema.name:
        return f"decoded as {decoded.DESCRIPTOR.full_name}, schema says {schema.name}"
    return None


def main(argv: list[str]) -> int:
    partial = "--partial" in argv
    files = [a for a in argv if a != "--partial"]
    if not files:
        print(__doc__, file=sys.stderr)
        return 2
    for path in files:
        problem = check(path, partial)
        if problem:
            print(problem, file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
