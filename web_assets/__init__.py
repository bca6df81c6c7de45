"""Static files the dashboard serves (landing page, icons, styles); filled by the dashboard (issue 3)."""
