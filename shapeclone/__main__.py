from shapeclone.cli import main
import sys
sys.exit(main())
