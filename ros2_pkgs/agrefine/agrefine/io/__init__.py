"""Files in and out: bounded decoding of untrusted documents, YAML files, output files written whole,
what a run leaves in its directory, and the PNG plots."""
