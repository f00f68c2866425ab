"""What a user sees: tables, figures, the HTML report, animations."""
