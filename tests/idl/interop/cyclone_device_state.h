/* Shared by the Cyclone DDS halves of the interoperability test
 * (cyclone_publisher.c, cyclone_subscriber.c): the participant and the
 * DeviceState topic on domain 0, and the sample both directions exchange.
 * Sample n: device_id, mode PASSIVE_TRAJECTORY, sequence_number n,
 * joint_position_si[0] = 0.001 n, force_N[2] = -2.5 (test_interop.cpp
 * writes and checks the same on the Fast DDS side). */
#ifndef REHAB_TESTS_CYCLONE_DEVICE_STATE_H
#define REHAB_TESTS_CYCLONE_DEVICE_STATE_H

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "dds/dds.h"
#include "device.h"

/* The topic "rehab/device_state" of a new participant (*participant); a
 * negative entity after a message naming `prog` when either cannot be made. */
static inline dds_entity_t device_state_topic(const char* prog, dds_entity_t* participant) {
  *participant = dds_create_participant(0, NULL, NULL);
  if (*participant < 0) {
    fprintf(stderr, "%s: cannot create participant: %s\n", prog, dds_strretcode(-*participant));
    return *participant;
  }
  const dds_entity_t topic =
      dds_create_topic(*participant, &rehab_msg_DeviceState_desc, "rehab/device_state", NULL, NULL);
  if (topic < 0) fprintf(stderr, "%s: cannot create topic: %s\n", prog, dds_strretcode(-topic));
  return topic;
}

static inline void fill_device_state(rehab_msg_DeviceState* s, const char* device_id, uint64_t n) {
  memset(s, 0, sizeof *s);
  strncpy(s->device_id, device_id, sizeof s->device_id - 1);
  s->mode = rehab_msg_EXERCISE_MODE_PASSIVE_TRAJECTORY;
  s->sequence_number = n;
  s->joint_position_si[0] = 0.001 * (double)n;
  s->force_N[2] = -2.5;
}

/* 1 when s is sample s->sequence_number of device_id as fill_device_state makes it. */
static inline int device_state_as_filled(const rehab_msg_DeviceState* s, const char* device_id) {
  return strcmp(s->device_id, device_id) == 0 && s->mode == rehab_msg_EXERCISE_MODE_PASSIVE_TRAJECTORY &&
         s->force_N[2] == -2.5 && s->joint_position_si[0] == 0.001 * (double)s->sequence_number;
}

#endif
