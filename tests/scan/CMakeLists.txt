# tests of src/scan: filled below
