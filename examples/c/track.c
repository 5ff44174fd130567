/* track: a recording CSV (docs/recording-format.md) through otolith's C ABI; prints
 * t_s,qw,qx,qy,qz (world_from_sensor, ENU) for every sample.
 *
 *   cc -std=c99 -I crates/otolith-c/include examples/c/track.c \
 *      target/release/libotolith_c.a -lm -lpthread -ldl -o track
 *   ./track session.csv ['{"tilt": {"time_constant_s": 1.5}}']
 *
 * The lines are parsed by the library (the same parser as otolith's Python and live
 * paths). Errors are one line on stderr, exit status 2. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "otolith.h"

#define MAX_LINE 65536

int main(int argc, char **argv) {
    if (argc < 2 || argc > 3) {
        fprintf(stderr, "usage: %s RECORDING.csv [PARAMS_JSON]\n", argv[0]);
        return 2;
    }
    FILE *input = fopen(argv[1], "r");
    if (input == NULL) {
        perror(argv[1]);
        return 2;
    }
    char err[512];
    OtolithTracker *tracker = otolith_tracker_new(argc == 3 ? argv[2] : NULL, err, sizeof err);
    if (tracker == NULL) {
        fprintf(stderr, "%s: %s\n", argv[0], err);
        fclose(input);
        return 2;
    }
    static char line[MAX_LINE];
    OtolithRecordingLayout *layout = NULL;
    long number = 0;
    int status = 0;
    printf("t_s,qw,qx,qy,qz\n");
    while (fgets(line, sizeof line, input) != NULL) {
        number++;
        if (otolith_recording_is_ignored(line)) {
            continue;
        }
        if (layout == NULL) {
            layout = otolith_recording_layout_new(line, err, sizeof err);
            if (layout == NULL) {
                fprintf(stderr, "%s:%ld: %s\n", argv[1], number, err);
                status = 2;
                break;
            }
            continue;
        }
        OtolithSample sample;
        if (otolith_recording_parse_line(layout, line, &sample, err, sizeof err) != OTOLITH_LINE_SAMPLE) {
            fprintf(stderr, "%s:%ld: %s\n", argv[1], number, err);
            status = 2;
            break;
        }
        OtolithOutput out;
        if (otolith_tracker_update(tracker, &sample, &out) != OTOLITH_OK) {
            fprintf(stderr, "%s:%ld: update failed\n", argv[1], number);
            status = 1;
            break;
        }
        printf("%.17g,%.17g,%.17g,%.17g,%.17g\n", sample.t_s, out.quaternion[0], out.quaternion[1],
               out.quaternion[2], out.quaternion[3]);
    }
    if (status == 0 && layout == NULL) {
        fprintf(stderr, "%s: no header row\n", argv[1]);
        status = 2;
    }
    otolith_recording_layout_free(layout);
    otolith_tracker_free(tracker);
    fclose(input);
    return status;
}
