"""The launcher: node parameters, processes, domain reservation."""
