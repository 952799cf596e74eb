"""Monte-Carlo campaigns: spec -> plan -> runs (pool or Ray) -> table, summary, plots. See docs/campaigns.md."""
