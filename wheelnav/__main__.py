from wheelnav.cli import main

raise SystemExit(main())
