#!/usr/bin/env python3
"""validate_events.py SCHEMA FILE...: every line of every FILE (kiln build --json output) is
one JSON object valid against SCHEMA (docs/build-events.schema.json). Prints FILE:LINE and
what is wrong for each bad line; exits 1 when any is, 2 when jsonschema is missing."""
import json
import sys

try:
    import jsonschema
except ImportError:
    sys.exit("validate_events.py: python3-jsonschema is not installed (scripts/install-deps.sh)")

schema = json.load(open(sys.argv[1]))
jsonschema.Draft202012Validator.check_schema(schema)
validator = jsonschema.Draft202012Validator(schema)
bad = checked = 0
for path in sys.argv[2:]:
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                ev = json.loads(line)
            except ValueError as e:
                print(f"{path}:{n}: not JSON: {e}: {line.strip()[:200]}")
                bad += 1
                continue
            errors = list(validator.iter_errors(ev))
            checked += 1
            if errors:
                bad += 1
                best = jsonschema.exceptions.best_match(errors)
                print(f"{path}:{n}: {best.message} at {'/'.join(map(str, best.absolute_path)) or '(event)'}: {line.strip()[:300]}")
sys.exit(1 if bad else 0)
