"""One module per ``balbot`` subcommand; each defines its command function at module level."""
