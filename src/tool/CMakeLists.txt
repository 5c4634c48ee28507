# src/tool: filled in by its issue (see DESIGN.md §3). Nothing is built here yet.
