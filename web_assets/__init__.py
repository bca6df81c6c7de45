"""Static files the dashboard serves (landing page, icons, styles)."""
