/* plumb-hostsim: the Linux host simulator of the plumb sensor board. */
#include <stdio.h>
#include <string.h>

#include "hostsim.h"

static const char usage[] =
    "usage: plumb-hostsim COMMAND [OPTIONS]\n"
    "\n"
    "The plumb sensor board's application, running on Linux.\n"
    "\n"
    "Commands:\n"
    "  offline    run every sample of a recording (CSV) through the per-sample\n"
    "             ISR function and write the estimates (no bus, no timer)\n"
    "  run        the simulated board on a SocketCAN bus: SENSOR_SAMPLE frames\n"
    "             in, telemetry out, commands answered (timer or lock-step)\n"
    "\n"
    "'plumb-hostsim COMMAND --help' describes a command's options.\n";

int main(int argc, char **argv)
{
    if (argc < 2) {
        (void)fputs(usage, stderr);
        return 2;
    }
    if (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help")) {
        (void)fputs(usage, stdout);
        return 0;
    }
    if (!strcmp(argv[1], "offline")) return hostsim_offline(argc - 1, argv + 1);
    if (!strcmp(argv[1], "run")) return hostsim_run(argc - 1, argv + 1);
    (void)fprintf(stderr, "plumb-hostsim: unknown command '%s'\n%s", argv[1], usage);
    return 2;
}
