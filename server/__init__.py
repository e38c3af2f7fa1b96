"""The base station (issue 5 adds the REST API, storage and weed maps)."""
