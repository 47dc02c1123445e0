/*
 * A Cyclone DDS participant for the interoperability tests of the nodes
 * (tests/interop/cyclone/README.md). With CYCLONEDDS_URI naming a <Security>
 * configuration, it is a DDS Security peer of another implementation.
 *
 * usage: clock_peer read-clock DOMAIN_ID SECONDS
 *   reads /clock (rosgraph_msgs/Clock) for SECONDS and prints
 *   "cyclone peer: received N /clock samples, newest t = T s"
 * usage: clock_peer drive-reference DOMAIN_ID SECONDS
 *   stands in for the plant towards the reference node: publishes /clock
 *   ticks every 10 ms of simulated time and reads `reference`
 *   (quadrotor_msgs/TrajectoryReference); prints
 *   "cyclone peer: sent N /clock ticks up to T s, received M references,
 *    newest stamp S s at position X Y Z"
 * exit status: 0 (also when nothing was received: the caller decides),
 *   2 on bad arguments or when the participant, a topic, the writer or the
 *   reader cannot be made (a security configuration that Cyclone refuses, such
 *   as a governance for domains above 230, ends up here).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dds/dds.h"
#include "ros_types.h"

#define TICK_S 0.01
#define BATCH 64

static int fail(const char *what, dds_return_t rc) {
  fprintf(stderr, "cyclone peer: %s: %s\n", what, dds_strretcode(rc < 0 ? -rc : rc));
  return 2;
}

static int read_clock(dds_entity_t participant, const dds_qos_t *reliable, double seconds) {
  dds_entity_t clock_topic =
      dds_create_topic(participant, &rosgraph_msgs_msg_dds__Clock__desc, "rt/clock", NULL, NULL);
  if (clock_topic < 0) return fail("topic rt/clock", clock_topic);
  dds_entity_t clock_reader = dds_create_reader(participant, clock_topic, reliable, NULL);
  if (clock_reader < 0) return fail("reader rt/clock", clock_reader);
  long samples_read = 0;
  double newest_s = -1.0;
  const dds_time_t end = dds_time() + (dds_duration_t)(seconds * 1e9);
  while (dds_time() < end) {
    void *samples[BATCH] = {NULL};
    dds_sample_info_t infos[BATCH];
    int n;
    while ((n = dds_take(clock_reader, samples, infos, BATCH, BATCH)) > 0) {
      for (int i = 0; i < n; i++) {
        if (!infos[i].valid_data) continue;
        const rosgraph_msgs_msg_dds__Clock_ *tick = samples[i];
        const double t = tick->clock.sec + tick->clock.nanosec * 1e-9;
        samples_read++;
        if (t > newest_s) newest_s = t;
      }
      dds_return_loan(clock_reader, samples, n);
    }
    dds_sleepfor(DDS_MSECS(10));
  }
  printf("cyclone peer: received %ld /clock samples, newest t = %.3f s\n", samples_read, newest_s);
  return 0;
}

static int drive_reference(dds_entity_t participant, const dds_qos_t *reliable, double seconds) {

  dds_entity_t clock_topic =
      dds_create_topic(participant, &rosgraph_msgs_msg_dds__Clock__desc, "rt/clock", NULL, NULL);
  if (clock_topic < 0) return fail("topic rt/clock", clock_topic);
  dds_entity_t reference_topic = dds_create_topic(
      participant, &quadrotor_msgs_msg_dds__TrajectoryReference__desc, "rt/reference", NULL, NULL);
  if (reference_topic < 0) return fail("topic rt/reference", reference_topic);
  dds_entity_t clock_writer = dds_create_writer(participant, clock_topic, reliable, NULL);
  if (clock_writer < 0) return fail("writer rt/clock", clock_writer);
  dds_entity_t reference_reader = dds_create_reader(participant, reference_topic, reliable, NULL);
  if (reference_reader < 0) return fail("reader rt/reference", reference_reader);

  long ticks = 0, references = 0;
  double newest_s = -1.0, x = 0.0, y = 0.0, z = 0.0;
  const long last_tick = (long)(seconds / TICK_S);
  for (long k = 0; k <= last_tick; k++) {
    rosgraph_msgs_msg_dds__Clock_ tick;
    const double t = k * TICK_S;
    tick.clock.sec = (int32_t)t;
    tick.clock.nanosec = (uint32_t)((t - (double)tick.clock.sec) * 1e9 + 0.5);
    if (dds_write(clock_writer, &tick) == DDS_RETCODE_OK) ticks++;

    void *samples[BATCH] = {NULL};
    dds_sample_info_t infos[BATCH];
    int n;
    while ((n = dds_take(reference_reader, samples, infos, BATCH, BATCH)) > 0) {
      for (int i = 0; i < n; i++) {
        if (!infos[i].valid_data) continue;
        const quadrotor_msgs_msg_dds__TrajectoryReference_ *r = samples[i];
        const double stamp_s = r->header.stamp.sec + r->header.stamp.nanosec * 1e-9;
        references++;
        if (stamp_s > newest_s) {
          newest_s = stamp_s;
          x = r->position.x;
          y = r->position.y;
          z = r->position.z;
        }
      }
      dds_return_loan(reference_reader, samples, n);
    }
    dds_sleepfor(DDS_MSECS(10));
  }
  printf("cyclone peer: sent %ld /clock ticks up to %.2f s, received %ld references, "
         "newest stamp %.3f s at position %.17g %.17g %.17g\n",
         ticks, last_tick * TICK_S, references, newest_s, x, y, z);
  return 0;
}

int main(int argc, char **argv) {
  if (argc != 4 || (strcmp(argv[1], "read-clock") != 0 && strcmp(argv[1], "drive-reference") != 0)) {
    fprintf(stderr, "usage: clock_peer read-clock|drive-reference DOMAIN_ID SECONDS\n");
    return 2;
  }
  char *end = NULL;
  const unsigned long domain = strtoul(argv[2], &end, 10);
  if (*argv[2] == '\0' || *end != '\0' || domain > 232) {
    fprintf(stderr, "clock_peer: DOMAIN_ID %s: an integer 0..=232\n", argv[2]);
    return 2;
  }
  const double seconds = strtod(argv[3], &end);
  if (*argv[3] == '\0' || *end != '\0' || !(seconds > 0.0 && seconds <= 3600.0)) {
    fprintf(stderr, "clock_peer: SECONDS %s: a number in (0, 3600]\n", argv[3]);
    return 2;
  }

  dds_entity_t participant = dds_create_participant((dds_domainid_t)domain, NULL, NULL);
  if (participant < 0) return fail("participant", participant);
  dds_qos_t *reliable = dds_create_qos();
  dds_qset_reliability(reliable, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(reliable, DDS_HISTORY_KEEP_LAST, 1000);
  const int status = strcmp(argv[1], "read-clock") == 0 ? read_clock(participant, reliable, seconds)
                                                          : drive_reference(participant, reliable, seconds);
  dds_delete_qos(reliable);
  dds_delete(participant);
  return status;
}
