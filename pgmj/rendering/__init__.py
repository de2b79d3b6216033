"""Images, headless: the GL backend (`backend`), GL contexts (`contexts`), the reusable `renderer`, scene
decorations and the bicycle ghost (`ghost`), and matplotlib figures without pyplot (`figures`)."""
