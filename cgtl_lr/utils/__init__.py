"""Small shared helpers (video files, figures)."""
