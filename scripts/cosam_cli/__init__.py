"""The `cosam` command-line tool: topics, echo, record (and the sub-commands of others)."""
